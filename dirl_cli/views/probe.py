"""``dirl probe FILE``: what random rollouts of a world show, before any training (as
gymnasium's ``check_env`` is for an env).

From the world's start distribution, ``episodes`` rollouts of uniformly random actions
(Discrete: a uniformly random action) of at most ``steps`` steps each. Reported: how long
a rollout lasts before the env ends it (terminated or truncated), each coordinate's range
seen beside the observation space's bounds, and, for a task file, each atom of its spec:
the range of its value over every observation seen and whether it was ever true (an atom
never true under random actions is not impossible, but it says the edge must learn to
get there). The suggested time scale is the world's
:class:`~dirl_cli.envs.abilities.TimeScale` (what a task that leaves ``steps_per_edge``
out gets; a gymnasium world: its own time limit, at most 200), stated with where it comes
from, else the probe's own ``steps``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dirl_cli.predicates.balance import MIXED_SCALES


@dataclass
class ProbeReport:
    world: str
    episodes: int
    steps: int
    lengths: np.ndarray  # steps each rollout took before the env ended it (steps: never)
    names: list[str]
    seen_low: np.ndarray
    seen_high: np.ndarray
    space_low: np.ndarray
    space_high: np.ndarray
    atoms: list[tuple[str, float, float, float]] = field(default_factory=list)
    """(atom text, least value, greatest value, fraction of observations where it holds)."""
    mixed: list[tuple[str, list[tuple[str, float]]]] = field(default_factory=list)
    """(an and/or of the spec, [(atom text, span of its values)]) where the widest span is
    :data:`MIXED_SCALES` times the narrowest or more."""
    balances: bool = False
    """Whether ``dirl train`` puts an edge target's atoms in one scale in this world (it
    measures its atoms' scales, :class:`~dirl_cli.envs.abilities.AtomScales`, and shapes
    no route)."""
    time_scale: tuple[int, str] | None = None
    """The world's :class:`~dirl_cli.envs.abilities.TimeScale`: (steps, where from)."""
    env_steps: int = 0

    def suggested(self) -> tuple[int, str]:
        if self.time_scale is not None:  # what a task that leaves steps_per_edge out gets
            return self.time_scale
        return self.steps, f"the world states no time scale: the probe's {self.steps} steps"

    def lines(self) -> list[str]:
        ended = self.lengths < self.steps
        out = [
            f"probe {self.world}: {self.episodes} rollouts of random actions, at most "
            f"{self.steps} steps each ({self.env_steps:,} env steps)",
        ]
        if ended.any():
            out.append(
                f"  the env ended {int(ended.sum())} of {self.episodes} rollouts early: after "
                f"{int(np.median(self.lengths[ended]))} steps (median; fewest "
                f"{int(self.lengths[ended].min())})"
            )
        else:
            out.append(f"  no rollout was ended by the env within {self.steps} steps")
        out.append("  coordinates (seen under random actions; the observation space's bounds):")
        width = max(len(n) for n in self.names) if self.names else 1
        for n, lo, hi, slo, shi in zip(
            self.names, self.seen_low, self.seen_high, self.space_low, self.space_high, strict=True
        ):
            out.append(f"    {n:<{width}}  [{lo:.4g}, {hi:.4g}]   bounds [{slo:.4g}, {shi:.4g}]")
        if self.atoms:
            out.append("  atoms of the spec (value over every observation seen; how often true):")
            for text, lo, hi, frac in self.atoms:
                note = "  never true" if hi <= 0 else ""
                out.append(f"    {text}: [{lo:.4g}, {hi:.4g}], true on {100 * frac:.1f}%{note}")
        for text, spans in self.mixed:
            parts = ", ".join(f"{a} {span:.4g}" for a, span in spans)
            what = (
                "`dirl train` scales the atoms of an edge's target to the narrowest for its "
                "reward (not those of an `ensuring` part)"
                if self.balances
                else "the widest swamps the others in a reward (the min of an and, the max "
                "of an or)"
            )
            out.append(
                f"  note: in `{text}` the atoms' values span {parts}: {what}; `derived:` "
                'coordinates put them in one scale (docs/environments.md, "Atoms in '
                'different units")'
            )
        steps, why = self.suggested()
        out.append(f"  suggested steps_per_edge: {steps} ({why})")
        return out


def mixed_scales(spec: Any, spans: dict[Any, float]) -> list[tuple[str, list[tuple[str, float]]]]:
    """The and/or nodes of ``spec``'s predicates whose atoms' ``spans`` (atom -> max - min of
    its values) differ by :data:`MIXED_SCALES` or more, outermost first, each once."""
    from dirl_cli.spec.ast import And, Not, Or, atoms, iter_preds
    from dirl_cli.spec.printer import to_text

    out, seen = [], set()
    for pred in iter_preds(spec):
        stack = [pred]
        while stack:
            p = stack.pop(0)
            if isinstance(p, Not):
                stack.append(p.arg)
            if not isinstance(p, And | Or):
                continue
            got = [(to_text(a), spans[a]) for a in atoms(p) if a in spans]
            wide = [x for _, x in got if x > 0]
            if len(wide) > 1 and max(wide) >= MIXED_SCALES * min(wide):
                text = to_text(p)
                if text not in seen:  # the same and/or elsewhere in the spec: one note
                    seen.add(text)
                    out.append((text, got))
                continue  # its parts are in the note
            stack += [p.left, p.right]
    return out


def probe_world(
    envdef: Any,
    atoms: dict[Any, Any] | None,
    episodes: int,
    steps: int,
    seed: int,
    spec: Any = None,
) -> ProbeReport:
    """Roll out random actions in ``envdef``'s world; ``atoms``: spec atom -> bound function;
    ``spec``: the task's spec (its and/or of atoms in different scales are noted)."""
    from dirl_cli.envs.probing import random_rollouts, span
    from dirl_cli.envs.registry import make_sim
    from dirl_cli.spec.printer import to_text

    rng = np.random.default_rng(seed)
    sim = make_sim(envdef)
    try:
        o, lengths, env_steps = random_rollouts(sim, episodes, steps, rng)
        from dirl_cli.envs.abilities import (
            ObservationBounds,
            ObservationNames,
            TimeScale,
            get,
            reward_scales,
        )

        named = get(sim, ObservationNames)
        names = list(
            (named.obs_names if named is not None else None)
            or [f"obs[{i}]" for i in range(o.shape[1])]
        )
        bounded = get(sim, ObservationBounds)
        low, high = (
            bounded.obs_bounds
            if bounded is not None
            else (np.full(o.shape[1], -np.inf), np.full(o.shape[1], np.inf))
        )
        scale = get(envdef, TimeScale)
        rows, spans = [], {}
        for atom, fn in (atoms or {}).items():
            v = np.asarray(fn(o), dtype=np.float64)
            rows.append((to_text(atom), float(v.min()), float(v.max()), float((v > 0).mean())))
            spans[atom] = span(v)
        return ProbeReport(
            world=envdef.name,
            episodes=episodes,
            steps=steps,
            lengths=lengths,
            names=[str(n) for n in names],
            seen_low=o.min(axis=0),
            seen_high=o.max(axis=0),
            space_low=np.asarray(low, dtype=np.float64),
            space_high=np.asarray(high, dtype=np.float64),
            atoms=rows,
            mixed=mixed_scales(spec, spans) if spec is not None else [],
            balances=reward_scales(envdef) is not None,
            time_scale=None if scale is None else (scale.steps_per_edge(), scale.describe()),
            env_steps=env_steps,
        )
    finally:
        sim.close()
