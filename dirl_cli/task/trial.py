"""One reset and one step of a task's world as training will use it (``dirl check``, and
``dirl train`` before it trains).

A world can pass every check of its file and still fail when it is built and stepped: an
id its simulator does not know, state attributes it cannot save, reset options it
refuses, a wrapper that raises, an observation that changes its keys after the first
reset, more coordinates than any learner can hold. :func:`trial_step` builds the
simulator the way training does (``bind_task``: the same definition, restore or replay
mode), resets two copies from the world's start distribution, evaluates every atom of the
spec on the observations, steps once with the middle of the action bounds, reads the states
back and restores them; whatever fails is one :class:`~dirl_cli.core.errors.DirlError` naming
the env file, what was being done and the error, never a traceback. The probe uses its own
random generator and its own simulator (closed after), so training's random streams and
results do not change.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import DirlError, one_line

MAX_COORDS = 4096
"""Most observation, state or action coordinates of a world: a policy's first layer is
``hidden x coordinates`` and training keeps ``rollouts x steps x coordinates`` float64
states (``limits.STATES_PER_COORD`` is derived for 64 coordinates); 4096 is 100x the
widest shipped world (Fetch's MuJoCo state)."""


def _check_array(what: str, value: Any, shape: tuple[int, ...]) -> None:
    a = np.asarray(value)
    if a.shape != shape:
        raise ValueError(f"{what} has shape {a.shape}, expected {shape}")
    if a.dtype.kind not in "fiub":
        raise ValueError(f"{what} is {a.dtype}, not numbers")
    if not np.isfinite(a.astype(np.float64)).all():
        raise ValueError(f"{what} holds NaN or infinite values")


def trial_step(task: Any) -> None:
    """Build the task's world as training does, reset and step it once, evaluate every
    atom: a :class:`DirlError` located at the env file for whatever fails."""
    from dirl_cli.envs.worldfiles import digests
    from dirl_cli.task.bind import bind_task

    where = Path(task.env_path)
    digests(task.env)  # the files its kwargs name: regular files of bounded size, first
    bound = bind_task(task)
    step = "building the simulator"
    try:
        sim = bound.sim
        dims = {"observation": sim.obs_dim, "state": sim.state_dim, "action": sim.act_dim}
        for name, n in dims.items():
            if not isinstance(n, int | np.integer) or not 0 < int(n) <= MAX_COORDS:
                raise DirlError(
                    f"{where}: the world has {n} {name} coordinates; dirl takes 1 to "
                    f"{MAX_COORDS:,} (a policy's layers and the saved states grow with them)"
                )
        n = 2
        rng = np.random.default_rng(0)
        step = "drawing start states"
        states = sim.initial_states(n, rng)
        _check_array("a start state", states, (n, sim.state_dim))
        step = "resetting it"
        obs = sim.reset(states)
        _check_array("the observation after reset", obs, (n, sim.obs_dim))
        step = "evaluating the spec's atoms after reset"
        for atom, fn in bound.fns.items():
            _check_array(f"atom `{atom}`", fn(np.asarray(obs, dtype=np.float64)), (n,))
        step = "stepping it once"
        low, high = np.asarray(sim.act_low), np.asarray(sim.act_high)
        action = np.tile(np.where(np.isfinite(low + high), (low + high) / 2, 0.0), (n, 1))
        obs = sim.step(action)
        _check_array("the observation after a step", obs, (n, sim.obs_dim))
        step = "evaluating the spec's atoms after a step"
        for atom, fn in bound.fns.items():
            _check_array(f"atom `{atom}`", fn(np.asarray(obs, dtype=np.float64)), (n,))
        step = "saving its states"
        saved = sim.get_states()
        _check_array("a saved state", saved, (n, sim.state_dim))
        if sim.can_restore:
            step = "restoring a saved state"
            _check_array("the observation after a restore", sim.reset(saved), (n, sim.obs_dim))
    except DirlError:
        raise
    except (Exception, RecursionError) as e:
        text = one_line(" ".join(str(e).split()) or type(e).__name__, 300)
        raise DirlError(
            f"{where}: the world fails when training would use it ({step}): "
            f"{type(e).__name__}: {text}; fix the env file (or the env's code)"
        ) from None
    finally:
        try:
            bound.close()
        except Exception:
            pass
