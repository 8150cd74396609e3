"""A complete, tiny env kind, added by one ``ENV_KINDS`` entry and this file (as
``tests/methods/straight_line.py`` is for methods): a point on the square ``[0, size]^2``
that moves by its action (each coordinate in [-1, 1]) and stops at the border, starting
uniformly in ``[0, 1]^2``. Its atom ``near(x, y)`` holds strictly inside the square of side
1 centred on ``(x, y)``.

It declares every world ability (``tests/envs/test_kind_conformance.py`` holds it, and every
other kind, to their protocols) and one field that names code (``plugin``, never imported
by the toy: it is there so the trust check covers a kind's declared code fields).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np

from dirl_cli.core.codefields import code_field
from dirl_cli.envs.registry import EnvKind
from dirl_cli.files.dataclass_yaml import Range
from dirl_cli.predicates import NUMBER, PredicateRegistry, QuantFn
from dirl_cli.predicates.program import Program, box_margin

KIND = "toy"
HALF = 0.5  # half the side of near's square


@dataclass(frozen=True)
class ToyEnvDef:
    """A square world: ``size`` its side."""

    size: Annotated[float, Range(2.0, 100.0)] = 6.0
    """Side of the square."""
    plugin: str = code_field(default="")
    """A module the world would import (names code; the toy never imports it)."""
    kind: str = KIND
    name: str = KIND


class ToySim:
    """The batched simulator (a :class:`~dirl_cli.envs.base.VecSim`; state = observation)."""

    obs_dim = act_dim = state_dim = 2
    obs_names = ("x", "y")
    can_restore = True
    states_observed = True

    def __init__(self, defn: ToyEnvDef):
        self.size = float(defn.size)
        self.act_low, self.act_high = -np.ones(2), np.ones(2)
        self._s: np.ndarray | None = None

    def initial_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(0.0, 1.0, size=(n, 2))

    def states_valid(self, states: np.ndarray) -> np.ndarray:
        s = np.asarray(states, dtype=np.float64)
        return ((s >= 0.0) & (s <= self.size)).all(axis=1)

    def reset(self, states: np.ndarray) -> np.ndarray:
        self._s = np.array(states, dtype=np.float64)
        return self._s.copy()

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        assert self._s is not None
        a = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
        moved = np.clip(self._s + a, 0.0, self.size)
        self._s = moved if active is None else np.where(np.asarray(active)[:, None], moved, self._s)
        return self._s.copy()

    def get_states(self) -> np.ndarray:
        assert self._s is not None
        return self._s.copy()

    def close(self) -> None:
        self._s = None


REGISTRY = PredicateRegistry(KIND)


@REGISTRY.register("near", (("x", NUMBER), ("y", NUMBER)), doc="Be within 0.5 of (x, y) per axis.")
def near(args: tuple[Any, ...], defn: ToyEnvDef) -> QuantFn:
    x, y = float(args[0]), float(args[1])
    return Program(
        box_margin((0, 1), (x - HALF, y - HALF), (x + HALF, y + HALF)), f"near({x:g}, {y:g})"
    )


def check_file(defn: ToyEnvDef, loc: Any) -> None:
    """The toy's light check of its env file."""
    if defn.plugin and ":" in defn.plugin and not defn.plugin.partition(":")[2]:
        raise loc.error("`plugin` must be `module` or `module:name`", "plugin")


class ToyAbilities:
    """Every world ability, exactly: the square is convex, so a route is the straight way."""

    def __init__(self, defn: ToyEnvDef):
        self.defn, self.size = defn, float(defn.size)

    # RouteShaping: nothing blocks the straight way
    def route_reward(self, target, safe):
        return None

    # Reachability: an L-inf step of at most 1 per step
    def reachable(self, target, safe, starts: np.ndarray, horizon: int) -> np.ndarray:
        pts = self._grid()
        inside = pts[np.asarray(target(pts)) > 0]
        if not len(inside):
            return np.zeros(len(starts), dtype=bool)
        far = np.abs(starts[:, None, :] - inside[None, :, :]).max(axis=2).min(axis=1)
        return far <= horizon + 1e-9

    # RegionSampling
    def in_start(self, states: np.ndarray) -> np.ndarray:
        return ((states >= 0.0) & (states <= 1.0)).all(axis=1)

    def uniform_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(0.0, self.size, size=(n, 2))

    # RegionEmptiness: every atom is an axis-aligned square, so the grid cut by their sides
    # (and the midpoints between them) holds a point of every non-empty region
    def region_empty(self, region: Any, value) -> bool:
        from dirl_cli.spec.ast import atoms

        cuts: list[set[float]] = [{0.0, self.size}, {0.0, self.size}]
        for a in atoms(region):
            for k in (0, 1):
                c = float(a.args[k])
                cuts[k] |= {c - HALF, c + HALF}
        axes = []
        for c in cuts:
            xs = np.array(sorted(x for x in c if 0.0 <= x <= self.size))
            axes.append(np.union1d(xs, 0.5 * (xs[1:] + xs[:-1])))
        pts = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 2)
        return not (np.asarray(value(pts)) > 0).any()

    # TextMap
    def text_map(self, task: Any = None, graph: Any = None) -> str:
        return f"a {self.size:g} x {self.size:g} square; start in [0, 1]^2"

    def legend(self, task: Any, graph: Any, regions: dict[str, str]) -> str:
        return "\n".join(f"  {k}: {v}" for k, v in regions.items())

    # WorldPicture
    def draw(self, out: Path, title: str, task: Any = None, graph: Any = None) -> Path:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(3, 3))
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.set_xlim(0, self.size)
        ax.set_ylim(0, self.size)
        ax.set_title(title)
        out.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out)
        return out

    # TimeScale
    def steps_per_edge(self) -> int:
        return int(np.ceil(self.size)) + 2

    def describe(self) -> str:
        return f"the square's side, {self.size:g}, plus 2"

    # ValueBound: no point is farther than the diagonal from a square
    def atom_bound(self) -> float:
        return 2.0 * self.size + 2.0

    # EdgeAdvice
    def closest(self, best: float, where: np.ndarray, finals: np.ndarray) -> str:
        return f"came within {-best:.2f} of the target square, at ({where[0]:.1f}, {where[1]:.1f})"

    def advice(self, bound: Any, edge: Any, starts: np.ndarray) -> list[str]:
        return [
            f"  the straight way is free: try a larger train.steps_per_edge (now {bound.task.train.steps_per_edge})"
        ]

    def _grid(self) -> np.ndarray:
        g = np.linspace(0.0, self.size, int(4 * self.size) + 1)
        return np.stack(np.meshgrid(g, g, indexing="ij"), axis=-1).reshape(-1, 2)


ABILITIES = ("RouteShaping", "Reachability", "RegionSampling", "RegionEmptiness", "TextMap",
             "WorldPicture", "TimeScale", "ValueBound", "EdgeAdvice")  # fmt: skip

ENTRY = EnvKind(
    ToyEnvDef,
    sim="tests.envs.toy_world:ToySim",
    predicates="tests.envs.toy_world:REGISTRY",
    check_file="tests.envs.toy_world:check_file",
    train={"algo": "ars", "episodes_per_edge": 600, "steps_per_edge": 8, "estimate_episodes": 50},
    learners={"ars": {"step_size": 1.0, "directions": 8, "top": 4, "noise": 0.05}},
    abilities=dict.fromkeys(ABILITIES, "tests.envs.toy_world:ToyAbilities"),
    hint="# predicates: near(x, y); the square is [0, size]^2.",
)
"""The one registry entry: ``ENV_KINDS["toy"] = ENTRY``."""
