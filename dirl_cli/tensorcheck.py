"""Content checks of the tensors and arrays a method loads from a run directory.

A run's files are input like any other (docs/security.md): a hash that matches proves only
that whoever changed a file also changed the manifest. So every tensor and array of every
method (final policies, learner and resume states, controller tables, start-state pools)
is checked on load, before anything uses it: floats are float32 or float64 and finite
(NaN, Inf and float16 are refused, never evaluated as "success 0.000"), the standard
deviations of observation normalisers are positive, and integers appear only where a
method keeps integers (counters, generator states). Shapes are checked where the values
are used (the recorded architecture, the machine, the simulator).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.errors import CheckpointError

FLOATS = (np.dtype(np.float32), np.dtype(np.float64))
INTEGER_KEYS = ("counters", "gen")
"""Names (their last dotted part) of the arrays a method keeps as integers."""
POSITIVE_KEYS = ("obs_std",)
"""Names (their last dotted part) of the arrays that must be positive."""

_FIX = "the file was changed or damaged; restore it, or train the task again in a new run"


def _array(value: Any) -> np.ndarray:
    if hasattr(value, "detach"):  # a torch tensor of an old .pt file
        value = value.detach().cpu().numpy()
    return np.asarray(value)


def check_tensors(path: Path, tensors: dict[str, Any]) -> dict[str, Any]:
    """``tensors`` as loaded from ``path``, unchanged, after the checks above."""
    for name, value in tensors.items():
        a = _array(value)
        last = name.rsplit(".", 1)[-1]
        if last in INTEGER_KEYS:
            if a.dtype.kind not in "iu" or a.ndim != 1:
                raise CheckpointError(
                    f"{path}: `{name}` must be a vector of integers, got {a.dtype}{list(a.shape)}; {_FIX}"
                )
            if a.dtype.kind == "i" and (a < 0).any():
                raise CheckpointError(f"{path}: `{name}` holds a negative count; {_FIX}")
            continue
        if a.dtype not in FLOATS:
            raise CheckpointError(
                f"{path}: `{name}` is {a.dtype}, expected float32 or float64; {_FIX}"
            )
        if not np.isfinite(a).all():
            raise CheckpointError(f"{path}: `{name}` holds NaN or infinite values; {_FIX}")
        if last in POSITIVE_KEYS and (a <= 0).any():
            raise CheckpointError(f"{path}: `{name}` must be positive; {_FIX}")
    return tensors


def check_pool(path: Path, pool: Any, sim: Any) -> np.ndarray:
    """A start-state pool: (n, state_dim) floats, finite, inside the world where the
    simulator can say (rooms: not in a wall, not outside the grid)."""
    if not isinstance(pool, np.ndarray) or pool.dtype not in FLOATS:
        raise CheckpointError(
            f"{path}: a start-state pool must be a float array, got "
            f"{getattr(pool, 'dtype', type(pool).__name__)}; {_FIX}"
        )
    dim = sim.state_dim
    if pool.ndim != 2 or pool.shape[1] != dim:
        raise CheckpointError(
            f"{path}: a start-state pool must have shape (n, {dim}), got {pool.shape}; {_FIX}"
        )
    if not np.isfinite(pool).all():
        raise CheckpointError(f"{path}: the start-state pool holds NaN or infinite values; {_FIX}")
    from dirl_cli.envs.abilities import StateValidity, get

    validity = get(sim, StateValidity)
    if validity is not None and len(pool) and not np.asarray(validity.states_valid(pool)).all():
        bad = pool[np.flatnonzero(~np.asarray(validity.states_valid(pool)))[0]]
        raise CheckpointError(
            f"{path}: start state {np.array2string(bad, precision=3)} lies outside the world "
            f"(in a wall or outside the grid); {_FIX}"
        )
    return pool
