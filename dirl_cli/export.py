"""``dirl export``: the learned path policy as files that run without dirl.

Two formats:

* **TorchScript** (``path_policy.pt``): one self-contained file that runs the whole path
  policy of the paper's Section 4.2 with a plain ``torch.jit.load``: the edge policies of
  the chosen path *and* the edge switching, for which the target predicate of every path
  edge is compiled into the module. Interface::

      action, stage, steps = policy(obs, stage)          # call once per env step
      action, stage, steps = policy(obs, stage, steps)   # PathPolicy's exact bookkeeping

  ``obs`` is one observation ``(obs_dim,)`` or a batch ``(n, obs_dim)``; ``stage`` the
  int64 stage of each rollout (0 at the start; ``num_stages`` once the path is complete).
  The module first advances the stage when the current stage's target holds at ``obs``,
  then returns the action of the (new) stage's edge policy, zeros once the path is
  complete. As in :class:`~dirl_cli.planning.path_policy.PathPolicy`, the first edge may
  complete at once, every later one needs at least one step in its stage: ``steps``
  counts them (the returned ``steps`` includes the step about to be taken). Left out,
  every stage is taken to have had its step, which is exact when the module is called
  once per environment step from stage 0.
* **ONNX** (``edge-<k>.onnx`` per path edge, ``target-<k>.onnx`` per target predicate when
  it compiles, ``manifest.json``): the manifest describes the path (stages, the target
  and safety predicates as SPECTRL text and as *primitive programs*, the observation
  layout, the action bounds) so that any runtime can switch edges itself.

**Predicate programs.** The switching needs every target's quantitative value outside
numpy. A predicate compiles to a small tree of JSON-able primitives:

* ``{"box": {"dims": [i, ..], "low": [..], "high": [..]}}``: the L-inf margin inside the
  box, minus the L1 distance to it outside (rooms ``reach``);
* ``{"ball": {"dims": [i, ..], "center": [..], "radius": r}}``: ``r - ||obs[dims] - center||``;
* ``{"ball": {"A": [[..], ..], "b": [..], "radius": r}}``: ``r - ||A obs + b||`` (Euclidean);
* ``{"affine": {"dims": [i, ..], "weights": [..], "bias": c}}``: ``sum_k w_k obs[i_k] + c``;
* ``{"neg": P}``, ``{"min": [P, ..]}``, ``{"max": [P, ..]}``: ``!``, ``&``, ``|``;
* ``{"const": true}`` / ``{"const": false}``: ``true`` / ``false`` (+-inf).

An atom gets its program from its bound quantitative function's ``primitive()`` method
when it has one (how a ``kind: gymnasium`` predicate module makes its atoms exportable,
without importing dirl), else from ``BUILTIN_PROGRAMS`` for the built-in worlds (rooms
``reach``/``avoid``, every Fetch predicate). An atom with neither cannot be exported to
TorchScript (a :class:`~dirl_cli.errors.DirlError` names it); the ONNX export then keeps
its edge policies and leaves that target's model out. Every program is checked against
its numpy predicate on the observations of sample rollouts before anything is written.
"""

from __future__ import annotations

import io
import json
import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dirl_cli import checkpoint as ck
from dirl_cli.errors import DirlError
from dirl_cli.spec.ast import And, Atom, Const, Not, Or, Pred
from dirl_cli.spec.printer import to_text

FORMATS = ("torchscript", "onnx")
EXPORT_FORMAT = "dirl-export/1"
TORCHSCRIPT_FILE = "path_policy.pt"
MANIFEST_FILE = "manifest.json"
ONNX_OPSET = 17
ONNX_IR_VERSION = 8  # what opset 17 needs; old runtimes load it too
DTYPES = {"float32": torch.float32, "float64": torch.float64}

SWITCHING = (
    "Start at stage 0. At each step, first advance: if stage < num_stages and the target of "
    "the current stage holds at the observation (its value > 0), move to the next stage; the "
    "target of stage 0 may hold at once, a later stage's only after at least one step in that "
    "stage. Then act with the edge policy of the (new) stage; once stage == num_stages the "
    "path is complete and the action is zero."
)


class UnsupportedAtom(DirlError):
    """An atom whose quantitative function has no primitive form."""

    def __init__(self, atom: Atom, kind: str):
        self.atom = atom
        text = to_text(atom)
        super().__init__(
            f"cannot compile `{text}` for export: the `{kind}` predicate `{atom.name}` has no "
            "primitive form (a bound predicate provides one with a `primitive()` method; see "
            "docs/export.md). `dirl export --format onnx` exports the edge policies anyway and "
            "leaves the switching to you"
        )


# ------------------------------------------------------------------ predicate programs


@dataclass(frozen=True)
class Box:
    dims: tuple[int, ...]
    low: np.ndarray
    high: np.ndarray


@dataclass(frozen=True)
class Ball:
    A: np.ndarray  # (k, obs_dim)
    b: np.ndarray  # (k,)
    radius: float


@dataclass(frozen=True)
class Affine:
    w: np.ndarray  # (obs_dim,)
    bias: float


@dataclass(frozen=True)
class Neg:
    arg: Any


@dataclass(frozen=True)
class Reduce:
    op: str  # "min" | "max"
    args: tuple[Any, ...]


@dataclass(frozen=True)
class Constant:
    holds: bool


Node = Box | Ball | Affine | Neg | Reduce | Constant
_FORMS = ("box", "ball", "affine", "neg", "min", "max", "const")


def _fail(where: str, why: str) -> DirlError:
    return DirlError(f"primitive form of {where}: {why}")


def _floats(x: Any, where: str, what: str, n: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail(where, f"`{what}` must be a list of numbers") from None
    if a.ndim != 1 or (n is not None and len(a) != n):
        raise _fail(where, f"`{what}` must be a list of {n if n is not None else 'some'} numbers")
    return a


def _dims(x: Any, obs_dim: int, where: str) -> tuple[int, ...]:
    if (
        not isinstance(x, list | tuple)
        or not x
        or not all(isinstance(i, int | np.integer) for i in x)
    ):
        raise _fail(where, "`dims` must be a non-empty list of observation indices")
    bad = [int(i) for i in x if not 0 <= int(i) < obs_dim]
    if bad:
        raise _fail(where, f"observation index {bad[0]} is outside 0..{obs_dim - 1}")
    return tuple(int(i) for i in x)


def parse_program(p: Any, obs_dim: int, where: str = "a predicate") -> Node:
    """A primitive program (the JSON-able dict form) as checked nodes."""
    if not isinstance(p, dict) or len(p) != 1:
        raise _fail(where, f"expected a mapping with one of {', '.join(_FORMS)}, got {p!r}")
    ((form, body),) = p.items()
    if form == "const":
        if not isinstance(body, bool):
            raise _fail(where, "`const` takes true or false")
        return Constant(body)
    if form == "neg":
        return Neg(parse_program(body, obs_dim, where))
    if form in ("min", "max"):
        if not isinstance(body, list | tuple) or not body:
            raise _fail(where, f"`{form}` takes a non-empty list of programs")
        return Reduce(form, tuple(parse_program(q, obs_dim, where) for q in body))
    if not isinstance(body, dict):
        raise _fail(where, f"`{form}` takes a mapping")
    if form == "box":
        dims = _dims(body.get("dims"), obs_dim, where)
        low = _floats(body.get("low"), where, "low", len(dims))
        high = _floats(body.get("high"), where, "high", len(dims))
        return Box(dims, low, high)
    if form == "ball":
        radius = float(body.get("radius", 0.0))
        if "A" in body:
            A = np.asarray(body["A"], dtype=np.float64)
            if A.ndim != 2 or A.shape[1] != obs_dim:
                raise _fail(where, f"`A` must be a k x {obs_dim} matrix")
            b = _floats(body.get("b", [0.0] * len(A)), where, "b", len(A))
            return Ball(A, b, radius)
        dims = _dims(body.get("dims"), obs_dim, where)
        centre = _floats(body.get("center"), where, "center", len(dims))
        A = np.zeros((len(dims), obs_dim))
        A[np.arange(len(dims)), dims] = 1.0
        return Ball(A, -centre, radius)
    if form == "affine":
        dims = _dims(body.get("dims"), obs_dim, where)
        weights = _floats(body.get("weights", [1.0] * len(dims)), where, "weights", len(dims))
        w = np.zeros(obs_dim)
        np.add.at(w, list(dims), weights)
        return Affine(w, float(body.get("bias", 0.0)))
    raise _fail(where, f"unknown form `{form}`; expected one of {', '.join(_FORMS)}")


def program_json(node: Node) -> Any:
    """The dict form of checked nodes (dense ``A`` for balls, dense weights for affines)."""
    if isinstance(node, Box):
        return {
            "box": {"dims": list(node.dims), "low": node.low.tolist(), "high": node.high.tolist()}
        }
    if isinstance(node, Ball):
        return {"ball": {"A": node.A.tolist(), "b": node.b.tolist(), "radius": node.radius}}
    if isinstance(node, Affine):
        dims = [int(i) for i in np.flatnonzero(node.w)]
        return {"affine": {"dims": dims, "weights": node.w[dims].tolist(), "bias": node.bias}}
    if isinstance(node, Neg):
        return {"neg": program_json(node.arg)}
    if isinstance(node, Reduce):
        return {node.op: [program_json(a) for a in node.args]}
    return {"const": node.holds}


def eval_program(node: Node, obs: np.ndarray) -> np.ndarray:
    """The program's value on observations (n, obs_dim), in numpy (float64)."""
    obs = np.asarray(obs, dtype=np.float64)
    if isinstance(node, Box):
        x = obs[:, list(node.dims)]
        m = np.minimum(x - node.low, node.high - x)
        inner = m.min(axis=1)
        return np.where(inner > 0.0, inner, np.minimum(m, 0.0).sum(axis=1))
    if isinstance(node, Ball):
        y = obs @ node.A.T + node.b
        return node.radius - np.sqrt((y * y).sum(axis=1))
    if isinstance(node, Affine):
        return obs @ node.w + node.bias
    if isinstance(node, Neg):
        return -eval_program(node.arg, obs)
    if isinstance(node, Reduce):
        op = np.minimum if node.op == "min" else np.maximum
        vals = [eval_program(a, obs) for a in node.args]
        out = vals[0]
        for v in vals[1:]:
            out = op(out, v)
        return out
    return np.full(len(obs), np.inf if node.holds else -np.inf)


# ---- where atoms get their programs


def _rooms_program(atom: Atom, fn: Any, env: Any) -> Any:
    from dirl_cli.predicates.rooms import CentreBoxValue

    if not isinstance(fn, CentreBoxValue):
        return None
    box = {"box": {"dims": [0, 1], "low": [fn.low0, fn.low1], "high": [fn.high0, fn.high1]}}
    return box if fn.sign > 0 else {"neg": box}


def _fetch_program(atom: Atom, fn: Any, env: Any) -> Any:
    from dirl_cli.predicates import fetch as F

    d = 31
    grip, obj, goal = (range(s.start, s.stop) for s in (F.GRIP, F.OBJECT, F.GOAL))

    def rows(pos: range | None, neg: range | None, offset=(0.0, 0.0, 0.0)):
        A = np.zeros((3, d))
        for k in range(3):
            if pos is not None:
                A[k, pos[k]] += 1.0
            if neg is not None:
                A[k, neg[k]] -= 1.0
        return A, -np.asarray(offset, dtype=np.float64)

    def width_row(target: float):
        a = np.zeros((1, d))
        a[0, 9] = a[0, 10] = 1.0
        return a, np.array([-target])

    def ball(parts, radius: float):
        A = np.concatenate([p[0] for p in parts])
        b = np.concatenate([p[1] for p in parts])
        return {"ball": {"A": A.tolist(), "b": b.tolist(), "radius": radius}}

    if atom.name == "NearObj":
        return ball([rows(grip, obj, F.NEAR_OFFSET), width_row(F.NEAR_WIDTH)], F.NEAR_EPS)
    if atom.name == "HoldingObj":
        return ball([rows(grip, obj), width_row(F.HOLD_WIDTH)], F.HOLD_EPS)
    if atom.name == "LiftedObj":
        return {"affine": {"dims": [5], "weights": [1.0], "bias": -F.LIFT_Z}}
    if atom.name == "ObjAt":
        (arg,) = atom.args
        if isinstance(arg, str) and arg == F.RANDOM_GOAL:
            return ball([rows(goal, obj), width_row(F.HOLD_WIDTH)], F.GOAL_EPS)
        if isinstance(arg, str):
            point = env.goals[arg]
            eps = float((getattr(env, "goal_eps", {}) or {}).get(arg, F.GOAL_EPS))
        else:
            point, eps = arg, F.GOAL_EPS
        return ball([rows(obj, None, point)], eps)
    return None


# (env kind, atom name) -> program builder for the built-in worlds; None means "no form"
BUILTIN_PROGRAMS: dict[tuple[str, str], Callable[[Atom, Any, Any], Any]] = {
    ("rooms", "reach"): _rooms_program,
    ("rooms", "avoid"): _rooms_program,
    ("fetch", "NearObj"): _fetch_program,
    ("fetch", "HoldingObj"): _fetch_program,
    ("fetch", "LiftedObj"): _fetch_program,
    ("fetch", "ObjAt"): _fetch_program,
}


def atom_program(atom: Atom, fn: Any, env: Any) -> Any:
    """The dict program of one bound atom; raises :class:`UnsupportedAtom`."""
    prim = getattr(fn, "primitive", None)
    if callable(prim):
        return prim()
    builder = BUILTIN_PROGRAMS.get((env.kind, atom.name))
    program = builder(atom, fn, env) if builder is not None else None
    if program is None:
        raise UnsupportedAtom(atom, env.kind)
    return program


def pred_program(pred: Pred, fns: dict[Atom, Any], env: Any) -> Any:
    """The dict program of a predicate: ``&`` min, ``|`` max, ``!`` neg."""
    if isinstance(pred, Atom):
        return atom_program(pred, fns[pred], env)
    if isinstance(pred, Const):
        return {"const": bool(pred.value)}
    if isinstance(pred, Not):
        return {"neg": pred_program(pred.arg, fns, env)}
    if isinstance(pred, And | Or):
        return {
            "min" if isinstance(pred, And) else "max": [
                pred_program(pred.left, fns, env),
                pred_program(pred.right, fns, env),
            ]
        }
    raise TypeError(f"not a predicate: {pred!r}")


# ------------------------------------------------------------------ torch modules
# Plain module classes: torch.jit.script compiles them into the saved file, so loading it
# needs torch alone.


class BoxValue(torch.nn.Module):
    def __init__(self, node: Box, dtype: torch.dtype):
        super().__init__()
        self.register_buffer("idx", torch.tensor(node.dims, dtype=torch.long))
        self.register_buffer("low", torch.as_tensor(node.low, dtype=dtype))
        self.register_buffer("high", torch.as_tensor(node.high, dtype=dtype))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = obs.index_select(1, self.idx)
        m = torch.minimum(x - self.low, self.high - x)
        inner = m.min(dim=1).values
        outer = torch.clamp(m, max=0.0).sum(dim=1)
        return torch.where(inner > 0.0, inner, outer)


class BallValue(torch.nn.Module):
    def __init__(self, node: Ball, dtype: torch.dtype):
        super().__init__()
        self.register_buffer("A", torch.as_tensor(node.A, dtype=dtype))
        self.register_buffer("b", torch.as_tensor(node.b, dtype=dtype))
        self.radius = float(node.radius)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        y = obs @ self.A.t() + self.b
        return self.radius - torch.sqrt((y * y).sum(dim=1))


class AffineValue(torch.nn.Module):
    def __init__(self, node: Affine, dtype: torch.dtype):
        super().__init__()
        self.register_buffer("w", torch.as_tensor(node.w, dtype=dtype))
        self.bias = float(node.bias)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return obs @ self.w + self.bias


class NegValue(torch.nn.Module):
    def __init__(self, arg: torch.nn.Module):
        super().__init__()
        self.arg = arg

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return -self.arg(obs)


class MinValue(torch.nn.Module):
    def __init__(self, args: list[torch.nn.Module]):
        super().__init__()
        self.args = torch.nn.ModuleList(args)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = torch.full((obs.size(0),), math.inf, dtype=obs.dtype, device=obs.device)
        for a in self.args:
            out = torch.minimum(out, a(obs))
        return out


class MaxValue(torch.nn.Module):
    def __init__(self, args: list[torch.nn.Module]):
        super().__init__()
        self.args = torch.nn.ModuleList(args)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        out = torch.full((obs.size(0),), -math.inf, dtype=obs.dtype, device=obs.device)
        for a in self.args:
            out = torch.maximum(out, a(obs))
        return out


class ConstValue(torch.nn.Module):
    def __init__(self, holds: bool):
        super().__init__()
        self.value = math.inf if holds else -math.inf

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.full((obs.size(0),), self.value, dtype=obs.dtype, device=obs.device)


def torch_program(node: Node, dtype: torch.dtype = torch.float32) -> torch.nn.Module:
    """A module mapping observations (n, obs_dim) to the program's values (n,)."""
    if isinstance(node, Box):
        return BoxValue(node, dtype)
    if isinstance(node, Ball):
        return BallValue(node, dtype)
    if isinstance(node, Affine):
        return AffineValue(node, dtype)
    if isinstance(node, Neg):
        return NegValue(torch_program(node.arg, dtype))
    if isinstance(node, Reduce):
        args = [torch_program(a, dtype) for a in node.args]
        return MinValue(args) if node.op == "min" else MaxValue(args)
    return ConstValue(node.holds)


def torch_policy(policy: Any, dtype: torch.dtype) -> torch.nn.Module:
    """:func:`~dirl_cli.algos.nets.to_torch_module` in ``dtype``, weights copied from float64."""
    from dirl_cli.algos.nets import to_torch_module

    m = to_torch_module(policy).to(dtype)
    with torch.no_grad():
        for name in ("obs_mean", "obs_std", "act_low", "act_high"):
            getattr(m, name).copy_(torch.as_tensor(getattr(policy, name), dtype=dtype))
        for lin, w, b in zip(m.layers, policy.weights, policy.biases, strict=True):
            lin.weight.copy_(torch.as_tensor(w, dtype=dtype))
            lin.bias.copy_(torch.as_tensor(b, dtype=dtype))
    return m.eval()


class PathPolicyModule(torch.nn.Module):
    """The path policy with its edge switching (see the module docstring for the interface)."""

    def __init__(
        self,
        policies: list[torch.nn.Module],
        targets: list[torch.nn.Module],
        obs_dim: int,
        act_dim: int,
        act_low: np.ndarray,
        act_high: np.ndarray,
        dtype: torch.dtype,
        metadata: str = "{}",
    ):
        super().__init__()
        if len(policies) != len(targets) or not policies:
            raise ValueError("one target per edge policy, at least one edge")
        self.policies = torch.nn.ModuleList(policies)
        self.targets = torch.nn.ModuleList(targets)
        self.num_stages = len(policies)
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        self.register_buffer("act_low", torch.as_tensor(act_low, dtype=dtype))
        self.register_buffer("act_high", torch.as_tensor(act_high, dtype=dtype))
        self.metadata = metadata

    def forward(
        self, obs: torch.Tensor, stage: torch.Tensor, steps: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        single = obs.dim() == 1
        x = obs.to(self.act_low.dtype).reshape(-1, self.obs_dim)
        n = x.size(0)
        st = stage.to(torch.long).reshape(-1)
        if st.size(0) == 1:  # one stage for the whole batch
            st = st.expand(n)
        if st.size(0) != n:
            raise ValueError("stage needs one entry per observation (or one for all)")
        if steps is None:
            k = torch.ones_like(st)
        else:
            k = steps.to(torch.long).reshape(-1)
            if k.size(0) == 1:
                k = k.expand(n)
            if k.size(0) != n:
                raise ValueError("steps needs one entry per observation (or one for all)")
        value = torch.zeros(n, dtype=x.dtype, device=x.device)
        for j, target in enumerate(self.targets):
            value = torch.where(st == j, target(x), value)
        hit = (st < self.num_stages) & ((st == 0) | (k > 0)) & (value > 0.0)
        st = st + hit.to(torch.long)
        k = torch.where(hit, torch.zeros_like(k), k)
        action = torch.zeros(n, self.act_dim, dtype=x.dtype, device=x.device)
        for j, policy in enumerate(self.policies):
            action = torch.where((st == j).unsqueeze(1), policy(x), action)
        k = k + (st < self.num_stages).to(torch.long)
        if single:
            return action.reshape(self.act_dim), st.reshape(()), k.reshape(())
        return action, st, k


# ------------------------------------------------------------------ the exported path


@dataclass
class ExportedPath:
    """What every export needs from a loaded run: policies, programs, descriptions."""

    run: Any  # evaluate.LoadedRun
    stages: list[dict[str, Any]]  # one per path edge: edge, src, dst, target, safety, ...
    programs: list[Node | None]  # target program of each stage (None: no primitive form)
    unsupported: list[UnsupportedAtom | None]
    obs_names: list[str] | None
    start_mode: str


FETCH_OBS_NAMES = (
    [f"grip_{a}" for a in "xyz"]
    + [f"object_{a}" for a in "xyz"]
    + [f"object_rel_{a}" for a in "xyz"]
    + ["finger_0", "finger_1"]
    + [f"object_rot_{a}" for a in "xyz"]
    + [f"object_velp_{a}" for a in "xyz"]
    + [f"object_velr_{a}" for a in "xyz"]
    + [f"grip_velp_{a}" for a in "xyz"]
    + ["finger_vel_0", "finger_vel_1"]
    + [f"goal_{a}" for a in "xyz"]
    + [f"goal_minus_object_{a}" for a in "xyz"]
)


def _obs_names(run: Any) -> list[str] | None:
    names = getattr(run.bound.sim, "obs_names", None)
    if names is not None:
        return [str(x) for x in names]
    kind = run.bound.task.env.kind
    if kind == "rooms":
        return ["s0", "s1"]
    if kind == "fetch":
        return list(FETCH_OBS_NAMES)
    return None


def prepare(run: Any) -> ExportedPath:
    """Describe the run's path and compile its targets (unsupported ones are recorded)."""
    b = run.bound
    env = b.task.env
    graph = run.graph
    obs_dim = b.sim.obs_dim
    stages, programs, unsupported = [], [], []
    for k, key in enumerate(run.path_edges):
        rec = run.manifest["edges"][key]
        edge = graph.edge(int(rec["src"]), int(rec["dst"]))
        target = graph.target(edge)
        try:
            node = parse_program(pred_program(target, b.fns, env), obs_dim, f"`{to_text(target)}`")
            why = None
        except UnsupportedAtom as e:
            node, why = None, e
        programs.append(node)
        unsupported.append(why)
        stages.append(
            {
                "stage": k,
                "edge": key,
                "src": edge.src,
                "dst": edge.dst,
                "target": to_text(target),
                "safety": edge.safety.text(),
                "needs_step": k > 0,
                "max_steps": b.task.train.steps_per_edge,
                "train_estimate": rec["estimate"],
                "target_program": None if node is None else program_json(node),
            }
        )
    mode = run.manifest.get("start_mode") or ("restore" if b.sim.can_restore else "replay")
    return ExportedPath(run, stages, programs, unsupported, _obs_names(run), mode)


def sample_rollouts(run: Any, episodes: int, seed: int = 0):
    """Rollouts of dirl's own path policy: (obs (n, H+1, d), stages (n, H+1), actions, lengths)."""
    from dirl_cli.evaluate import default_horizon, rollout_path
    from dirl_cli.planning.path_policy import PathPolicy

    horizon = default_horizon(run)
    traj, stages, lengths = rollout_path(run, episodes, horizon, np.random.default_rng([seed, 7]))
    targets = [run.bound.pred_fn(run.graph.region(v)) for v in run.path[1:]]
    pp = PathPolicy(run.policies, targets, run.bound.sim.act_dim)
    actions = np.stack([pp.act(traj[:, t], stages[:, t]) for t in range(traj.shape[1])], axis=1)
    return traj, stages, actions, lengths


def check_programs(ep: ExportedPath, obs: np.ndarray) -> float:
    """Largest gap between each program and its numpy predicate on ``obs``; raises if wrong."""
    worst = 0.0
    for st, node in zip(ep.stages, ep.programs, strict=True):
        if node is None:
            continue
        edge = ep.run.graph.edge(st["src"], st["dst"])
        want = np.asarray(ep.run.bound.pred_fn(ep.run.graph.target(edge))(obs), dtype=np.float64)
        got = eval_program(node, obs)
        with np.errstate(invalid="ignore"):
            same_inf = np.isinf(want) & (want == got)
            gap = np.where(same_inf, 0.0, np.abs(want - got))
        tol = 1e-9 * (1.0 + np.abs(np.where(np.isfinite(want), want, 0.0)))
        bad = ~(gap <= tol)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise DirlError(
                f"internal: the compiled target `{st['target']}` disagrees with its predicate "
                f"(value {got[i]:g} instead of {want[i]:g} at observation {obs[i].tolist()})"
            )
        worst = max(worst, float(gap.max(initial=0.0)))
    return worst


def _common_manifest(ep: ExportedPath, fmt: str) -> dict[str, Any]:
    run = ep.run
    sim = run.bound.sim
    m = run.manifest
    return {
        "format": EXPORT_FORMAT,
        "export": fmt,
        "run": str(run.run_dir),
        "name": m.get("name"),
        "spec": m.get("spec"),
        "env": m.get("env"),
        "start_mode": ep.start_mode,
        "path": list(run.path),
        "num_stages": len(ep.stages),
        "observation": {"dim": int(sim.obs_dim), "names": ep.obs_names},
        "action": {
            "dim": int(sim.act_dim),
            "low": np.asarray(sim.act_low, dtype=float).tolist(),
            "high": np.asarray(sim.act_high, dtype=float).tolist(),
            "complete": "zeros once the path is complete",
        },
        "switching": SWITCHING,
        "versions": ck.versions(),
    }


# ------------------------------------------------------------------ TorchScript


def build_module(ep: ExportedPath, dtype: torch.dtype = torch.float32, metadata: str = "{}"):
    """The scripted :class:`PathPolicyModule`; raises the first :class:`UnsupportedAtom`."""
    for why in ep.unsupported:
        if why is not None:
            raise why
    sim = ep.run.bound.sim
    policies = [torch_policy(p, dtype) for p in ep.run.policies]
    targets = [torch_program(node, dtype) for node in ep.programs]
    module = PathPolicyModule(
        policies,
        targets,
        int(sim.obs_dim),
        int(sim.act_dim),
        np.asarray(sim.act_low, dtype=float),
        np.asarray(sim.act_high, dtype=float),
        dtype,
        metadata,
    ).eval()
    for p in module.parameters():
        p.requires_grad_(False)
    return script(module)


def script(module: torch.nn.Module):
    """``torch.jit.script``, quietly: torch >= 2.10 deprecates TorchScript but still runs it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return torch.jit.script(module)


def run_module(module: Any, obs: np.ndarray, dtype: torch.dtype = torch.float32):
    """Drive ``module`` along recorded trajectories (n, T, d): (actions, stages), each per step."""
    n, T, _ = obs.shape
    stage = torch.zeros(n, dtype=torch.long)
    steps = torch.zeros(n, dtype=torch.long)
    acts, stages = [], []
    with torch.no_grad():
        for t in range(T):
            a, stage, steps = module(torch.as_tensor(obs[:, t], dtype=dtype), stage, steps)
            acts.append(a.double().numpy())
            stages.append(stage.numpy())
    return np.stack(acts, axis=1), np.stack(stages, axis=1)


def compare(module: Any, traj, stages, actions, lengths, dtype: torch.dtype) -> dict[str, Any]:
    """How well ``module`` reproduces dirl's path policy on its own rollouts."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny batches: a thread pool only contends
    try:
        got_a, got_s = run_module(module, traj, dtype)
    finally:
        torch.set_num_threads(threads)
    T = traj.shape[1]
    live = np.arange(T)[None, :] <= lengths[:, None]  # steps each rollout really took
    stage_ok = (got_s == stages) | ~live
    err = np.abs(got_a - actions)[live]
    return {
        "episodes": len(traj),
        "steps": int(live.sum()),
        "stage_mismatches": int((~stage_ok).sum()),
        "max_action_error": float(err.max(initial=0.0)),
    }


def export_torchscript(
    run: Any, out_dir: Path, *, dtype: str = "float32", verify: int = 32, seed: int = 0
) -> dict[str, Any]:
    """Write ``out_dir/path_policy.pt`` (+ ``manifest.json``); returns the manifest."""
    if dtype not in DTYPES:
        raise DirlError(f"--dtype must be one of {', '.join(DTYPES)}, got `{dtype}`")
    ep = prepare(run)
    tdtype = DTYPES[dtype]
    manifest = _common_manifest(ep, "torchscript")
    manifest["stages"] = ep.stages
    manifest["torchscript"] = {
        "file": TORCHSCRIPT_FILE,
        "dtype": dtype,
        "call": "action, stage, steps = policy(obs, stage[, steps])",
        "inputs": {
            "obs": "(obs_dim,) or (n, obs_dim) float",
            "stage": "() or (n,) int64, 0 at the start",
            "steps": "optional, () or (n,) int64: steps taken in the current stage",
        },
        "outputs": {
            "action": "(act_dim,) or (n, act_dim)",
            "stage": "the stage after switching",
            "steps": "steps in that stage, counting the step about to be taken",
        },
    }
    module = build_module(ep, tdtype, "{}")
    if verify > 0:
        traj, stages, actions, lengths = sample_rollouts(run, verify, seed)
        check_programs(ep, traj.reshape(-1, traj.shape[-1]))
        manifest["verified"] = {
            "against": "dirl PathPolicy, rollouts from the start distribution",
            "seed": seed,
            **compare(module, traj, stages, actions, lengths, tdtype),
        }
    text = json.dumps(manifest, indent=2, allow_nan=True) + "\n"
    module = build_module(ep, tdtype, text)  # the file carries its own manifest
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.save(module, buf, _extra_files={"dirl.json": text})
    ck.atomic_write_bytes(out_dir / TORCHSCRIPT_FILE, buf.getvalue())
    ck.atomic_write_text(out_dir / MANIFEST_FILE, text)
    return manifest


# ------------------------------------------------------------------ ONNX


def _onnx():
    try:
        import onnx
        from onnx import TensorProto, helper, numpy_helper
    except ImportError:
        raise DirlError(
            "ONNX export needs the optional `onnx` extra: pip install -e '.[onnx]' "
            "(or pip install onnx onnxruntime)"
        ) from None
    return onnx, TensorProto, helper, numpy_helper


class _Graph:
    """A tiny builder of ONNX graphs: constants become initializers, names are generated."""

    def __init__(self, helper, numpy_helper):
        self.h, self.nh = helper, numpy_helper
        self.nodes: list[Any] = []
        self.inits: list[Any] = []
        self.count = 0

    def name(self, stem: str) -> str:
        self.count += 1
        return f"{stem}_{self.count}"

    def const(self, value: Any, dtype=np.float32) -> str:
        n = self.name("c")
        self.inits.append(self.nh.from_array(np.asarray(value, dtype=dtype), n))
        return n

    def op(self, op_type: str, *inputs: str, out: str | None = None, **attrs: Any) -> str:
        out = out or self.name(op_type.lower())
        self.nodes.append(self.h.make_node(op_type, list(inputs), [out], **attrs))
        return out


def _onnx_policy(g: _Graph, policy: Any, obs: str, out: str) -> str:
    x = g.op("Div", g.op("Sub", obs, g.const(policy.obs_mean)), g.const(policy.obs_std))
    n = len(policy.weights)
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases, strict=True)):
        x = g.op("Gemm", x, g.const(w), g.const(b), transB=1)
        if i < n - 1:
            x = g.op("Relu" if policy.activation == "relu" else "Tanh", x)
    low = np.asarray(policy.act_low, dtype=np.float64)
    half = 0.5 * (np.asarray(policy.act_high, dtype=np.float64) - low)
    y = g.op("Mul", g.op("Add", g.op("Tanh", x), g.const(1.0)), g.const(half))
    return g.op("Add", g.const(low), y, out=out)


def _onnx_program(g: _Graph, node: Node, obs: str, out: str | None = None) -> str:
    if isinstance(node, Box):
        x = g.op("Gather", obs, g.const(np.array(node.dims), np.int64), axis=1)
        m = g.op("Min", g.op("Sub", x, g.const(node.low)), g.op("Sub", g.const(node.high), x))
        inner = g.op("ReduceMin", m, axes=[1], keepdims=0)
        outer = g.op("ReduceSum", g.op("Min", m, g.const(0.0)), g.const([1], np.int64), keepdims=0)
        return g.op("Where", g.op("Greater", inner, g.const(0.0)), inner, outer, out=out)
    if isinstance(node, Ball):
        y = g.op("Gemm", obs, g.const(node.A), g.const(node.b), transB=1)
        s = g.op("ReduceSum", g.op("Mul", y, y), g.const([1], np.int64), keepdims=0)
        return g.op("Sub", g.const(node.radius), g.op("Sqrt", s), out=out)
    if isinstance(node, Affine):
        return g.op("Add", g.op("MatMul", obs, g.const(node.w)), g.const(node.bias), out=out)
    if isinstance(node, Neg):
        return g.op("Neg", _onnx_program(g, node.arg, obs), out=out)
    if isinstance(node, Reduce):
        args = [_onnx_program(g, a, obs) for a in node.args]
        return g.op("Min" if node.op == "min" else "Max", *args, out=out)
    shape = g.op("Shape", obs, end=1)
    value = g.h.make_tensor("v", 1, [1], [math.inf if node.holds else -math.inf])
    return g.op("ConstantOfShape", shape, value=value, out=out)


def _onnx_model(build: Callable[[_Graph], None], obs_dim: int, out_shape: list[Any], doc: str):
    onnx, TensorProto, helper, numpy_helper = _onnx()
    g = _Graph(helper, numpy_helper)
    build(g)
    graph = helper.make_graph(
        g.nodes,
        "dirl",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info(out_shape[0], TensorProto.FLOAT, ["batch", *out_shape[1:]])],
        initializer=g.inits,
    )
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", ONNX_OPSET)],
        producer_name="dirl",
        doc_string=doc,
    )
    model.ir_version = ONNX_IR_VERSION
    onnx.checker.check_model(model)
    return model


def _run_onnx(files: dict[str, bytes], ep: ExportedPath, obs: np.ndarray) -> dict[str, Any]:
    """Largest gaps of the ONNX models (onnxruntime, when installed) to dirl's numpy functions."""
    try:
        import onnxruntime as ort
    except ImportError:
        return {}
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1

    def run(name: str) -> np.ndarray:
        sess = ort.InferenceSession(files[name], opts, providers=["CPUExecutionProvider"])
        return sess.run(None, {"obs": obs.astype(np.float32)})[0].astype(np.float64)

    act_err, val_err = 0.0, 0.0
    for k, (pol, node) in enumerate(zip(ep.run.policies, ep.programs, strict=True)):
        act_err = max(act_err, float(np.abs(run(f"edge-{k}.onnx") - pol.act(obs)).max()))
        if node is not None:
            want = eval_program(node, obs)
            finite = np.isfinite(want)
            gap = np.abs(run(f"target-{k}.onnx")[finite] - want[finite])
            val_err = max(val_err, float(gap.max(initial=0.0)))
    return {"onnxruntime_max_action_error": act_err, "onnxruntime_max_target_error": val_err}


def export_onnx(run: Any, out_dir: Path, *, verify: int = 32, seed: int = 0) -> dict[str, Any]:
    """Write ``edge-<k>.onnx``, ``target-<k>.onnx`` and ``manifest.json``; returns the manifest."""
    _onnx()
    ep = prepare(run)
    sim = run.bound.sim
    obs_dim, act_dim = int(sim.obs_dim), int(sim.act_dim)
    manifest = _common_manifest(ep, "onnx")
    files: dict[str, bytes] = {}
    stages = []
    for k, (st, pol, node) in enumerate(zip(ep.stages, run.policies, ep.programs, strict=True)):
        name = f"edge-{k}.onnx"
        model = _onnx_model(
            lambda g, p=pol: _onnx_policy(g, p, "obs", "action"),
            obs_dim,
            ["action", act_dim],
            f"dirl edge policy {st['edge']} (stage {k})",
        )
        files[name] = model.SerializeToString()
        st = {**st, "policy": name, "target_model": None}
        if node is not None:
            tname = f"target-{k}.onnx"
            model = _onnx_model(
                lambda g, q=node: _onnx_program(g, q, "obs", "value"),
                obs_dim,
                ["value"],
                f"dirl target of stage {k}: {st['target']} (holds when > 0)",
            )
            files[tname] = model.SerializeToString()
            st["target_model"] = tname
        else:
            st["target_unsupported"] = str(ep.unsupported[k])
        stages.append(st)
    manifest["stages"] = stages
    manifest["onnx"] = {
        "opset": ONNX_OPSET,
        "policy": {
            "inputs": {"obs": ["batch", obs_dim]},
            "outputs": {"action": ["batch", act_dim]},
        },
        "target": {"inputs": {"obs": ["batch", obs_dim]}, "outputs": {"value": ["batch"]}},
        "dtype": "float32",
    }
    if verify > 0:
        traj, _, _, _ = sample_rollouts(run, verify, seed)
        obs = traj.reshape(-1, obs_dim)
        check_programs(ep, obs)
        manifest["verified"] = {
            "programs_checked_on": len(obs),
            "seed": seed,
            **_run_onnx(files, ep, obs),
        }
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        ck.atomic_write_bytes(out_dir / name, data)
    ck.write_json(out_dir / MANIFEST_FILE, manifest)
    return manifest


def export_run(
    run_dir: str | Path,
    fmt: str = "torchscript",
    out_dir: str | Path | None = None,
    *,
    dtype: str = "float32",
    verify: int = 32,
) -> tuple[Path, dict[str, Any]]:
    """Load a complete run and export its path policy; returns (directory, manifest)."""
    from dirl_cli.evaluate import load_run

    if fmt not in FORMATS:
        raise DirlError(f"--format must be `torchscript` or `onnx`, got `{fmt}`")
    if verify < 0:
        raise DirlError("--verify must be a non-negative number of rollouts")
    if fmt == "onnx":
        _onnx()  # fail before loading anything
        if dtype != "float32":
            raise DirlError("ONNX models are float32; --dtype applies to TorchScript only")
    run = load_run(run_dir)
    if not run.path:
        run.close()
        raise DirlError(
            f"{run_dir}: method `{run.record.method}` has no path policy to export (its policy "
            "keeps a reward-machine state; exporting it is not supported)"
        )
    out = Path(out_dir) if out_dir is not None else Path(run_dir) / "export" / fmt
    try:
        if fmt == "torchscript":
            manifest = export_torchscript(run, out, dtype=dtype, verify=verify)
        else:
            manifest = export_onnx(run, out, verify=verify)
    finally:
        run.bound.sim.close()
    return out, manifest


def stage_summary(stages: Sequence[dict[str, Any]]) -> list[str]:
    """One line per stage, for the CLI."""
    return [
        f"stage {s['stage']}: edge {s['edge']} until {s['target']}"
        + ("" if set(s["safety"].split(" then ")) == {"true"} else f" (safe: {s['safety']})")
        for s in stages
    ]
