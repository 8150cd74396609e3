"""The typed run record: :class:`RunManifest` and :class:`EdgeRecord`, and their JSON.

``manifest.json`` in a run directory is ``RunManifest.to_json()``; reading one is
``RunManifest.from_json(data, where)``, which checks every type and cross reference (and
raises :class:`~dirl_cli.core.errors.CheckpointError` naming the file) so that no reader
indexes a dict by string or trusts a value it did not check. The JSON keys and their
order are the run format ``dirl-run/1`` (see docs/file-formats.md); run directories
written before these classes existed load unchanged (``method`` defaults to ``dirl``).

A method that needs more than edges and a path keeps its own data in ``method_data``
(a JSON mapping, written only when not empty), so new methods add no top-level keys.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path
from typing import Any, ClassVar

from dirl_cli.core.errors import CheckpointError
from dirl_cli.core.registry import DEFAULT_METHOD, METHODS

FORMAT = "dirl-run/1"


def _inside(rel: str) -> bool:
    p = Path(rel)
    return not p.is_absolute() and ".." not in p.parts


_INT = (int,)
_NUM = (int, float)


def _finite_pair(x: Any) -> bool:
    return (
        isinstance(x, list)
        and len(x) == 2
        and all(isinstance(v, _NUM) and not isinstance(v, bool) for v in x)
        and all(0.0 <= v <= 1.0 for v in x)  # False for NaN
        and x[0] <= x[1]
    )


def _is_sha(x: Any) -> bool:
    return isinstance(x, str) and len(x) == 64 and all(c in "0123456789abcdef" for c in x)


@dataclass
class EdgeRecord:
    """One trained edge: its statistics and the files of its policy, states and log."""

    status: str
    src: int
    dst: int
    estimate: float
    successes: int
    episodes: int
    ci95: list[float]
    env_steps: int
    weights: str
    weights_sha256: str
    states: str
    states_sha256: str
    architecture: dict[str, Any]
    start_path: list[str]
    target: str = ""
    safety: str = ""
    cost: float | None = None
    train_env_steps: int = 0
    estimate_env_steps: int = 0
    iterations: int = 0
    wall_s: float = 0.0
    start_states: int = 0
    reached_states: int = 0
    log: str = ""
    stop: str = ""  # which rule stopped the learner, in words
    stop_rule: str = ""
    """That rule (a :class:`~dirl_cli.algos.base.StopRule` value); "" in older records."""
    retries: list[dict[str, Any]] = dataclasses.field(default_factory=list)
    """Learner runs given up and restarted with a fresh seed before the last one:
    {attempt, stop, iterations, env_steps} each."""
    store_key: str = ""
    """The edge's key (its last attempt's): the name of its record in an edge store."""
    reused_env_steps: int = 0
    """Of ``env_steps``, those spent by a run before this one: the edge (or its last
    attempt) was read from the edge store, and this is that record's own cost."""
    steps_per_edge: int = 0
    """The edge's step limit (``train.steps_per_edge``, or its route's with
    ``train.route_horizon``); 0 in runs written before it was recorded."""

    # the fields every record must carry, with their JSON types (checked by from_json)
    REQUIRED: ClassVar[dict[str, tuple[type, ...]]] = {
        "status": (str,),
        "src": _INT,
        "dst": _INT,
        "estimate": _NUM,
        "successes": _INT,
        "episodes": _INT,
        "ci95": (list,),
        "env_steps": _INT,
        "weights": (str,),
        "weights_sha256": (str,),
        "states": (str,),
        "states_sha256": (str,),
        "architecture": (dict,),
        "start_path": (list,),
    }

    # optional fields, checked when present
    OPTIONAL: ClassVar[dict[str, tuple[type, ...]]] = {
        "target": (str,),
        "safety": (str,),
        "cost": (*_NUM, type(None)),
        "train_env_steps": _INT,
        "estimate_env_steps": _INT,
        "iterations": _INT,
        "wall_s": _NUM,
        "start_states": _INT,
        "reached_states": _INT,
        "log": (str,),
        "stop": (str,),
        "stop_rule": (str,),
        "retries": (list,),
        "store_key": (str,),
        "reused_env_steps": _INT,
        "steps_per_edge": _INT,
    }

    @property
    def key(self) -> str:
        return f"{self.src}-{self.dst}"

    @property
    def done(self) -> bool:
        return self.status == "done"

    def step_limit(self, steps_per_edge: int) -> int:
        """The edge's own step limit; ``steps_per_edge`` (the task's) where the record has
        none (runs written before it was recorded)."""
        return self.steps_per_edge or steps_per_edge

    def to_json(self) -> dict[str, Any]:
        """The record as written in ``manifest.json`` (the key order of ``dirl-run/1``; ``stop``,
        ``stop_rule``, ``retries``, ``store_key``, ``reused_env_steps`` and ``steps_per_edge``
        only when set, so older records write back as they were)."""
        out = {k: getattr(self, k) for k in _EDGE_ORDER}
        for k in _EDGE_WHEN_SET:
            if not out[k]:
                del out[k]
        return out

    @classmethod
    def from_json(cls, key: str, rec: Any) -> EdgeRecord:
        """Check one edge record; raises ValueError saying what is wrong."""
        if not isinstance(rec, dict):
            raise ValueError(f"edge record {key!r} is not a mapping")
        for name, types in cls.REQUIRED.items():
            v = rec.get(name)
            if not isinstance(v, types) or isinstance(v, bool):
                raise ValueError(f"edge {key}: `{name}` is missing or has the wrong type")
        for name, types in cls.OPTIONAL.items():
            v = rec.get(name)
            if name in rec and (not isinstance(v, types) or isinstance(v, bool)):
                raise ValueError(f"edge {key}: `{name}` has the wrong type")
        if not _finite_pair(rec["ci95"]):
            raise ValueError(f"edge {key}: `ci95` must be two numbers [low, high] in [0, 1]")
        if key != f"{rec['src']}-{rec['dst']}":
            raise ValueError(f"edge record {key!r} describes edge {rec['src']}-{rec['dst']}")
        if not 0.0 <= rec["estimate"] <= 1.0 or not 0 <= rec["successes"] <= rec["episodes"]:
            raise ValueError(f"edge {key}: estimate or success count out of range")
        if "store_key" in rec and rec["store_key"] and not _is_sha(rec["store_key"]):
            raise ValueError(f"edge {key}: `store_key` is not a SHA-256 hex digest")
        if not 0 <= rec.get("reused_env_steps", 0) <= rec["env_steps"]:
            raise ValueError(f"edge {key}: `reused_env_steps` must be between 0 and `env_steps`")
        files = [rec["weights"], rec["states"], *([rec["log"]] if rec.get("log") else [])]
        if not all(_inside(f) for f in files):
            raise ValueError(f"edge {key}: file names must stay inside the run directory")
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in rec.items() if k in known})


_EDGE_ORDER = [
    "status",
    "src",
    "dst",
    "target",
    "safety",
    "estimate",
    "successes",
    "episodes",
    "ci95",
    "cost",
    "train_env_steps",
    "estimate_env_steps",
    "env_steps",
    "iterations",
    "wall_s",
    "start_path",
    "start_states",
    "reached_states",
    "architecture",
    "weights",
    "weights_sha256",
    "states",
    "states_sha256",
    "log",
]
_EDGE_WHEN_SET = ("stop", "stop_rule", "retries", "store_key", "reused_env_steps", "steps_per_edge")
"""Fields written only when set (:meth:`EdgeRecord.to_json`)."""
_EDGE_ORDER += _EDGE_WHEN_SET


_OPT = type(None)
# top-level keys with their JSON types, checked when present (readers format them)
_TOP_TYPES: dict[str, tuple[type, ...]] = {
    "name": (str,),
    "status": (str,),
    "created": (str,),
    "env": (dict, _OPT),
    "versions": (dict, _OPT),
    "seed": _INT,
    "start_mode": (str, _OPT),
    "search_wall_s": (*_NUM, _OPT),
    "processed": (list, _OPT),
    "path_lower_bound": (*_NUM, _OPT),
    "trained_env_steps": _INT,
}


def _check_path(path: Any, keys: Any, edges: dict[str, EdgeRecord]) -> None:
    """``path`` is a list of vertex ids, ``keys`` its edges' keys, each with a record in
    ``edges``; ValueError otherwise."""
    if not isinstance(path, list) or not all(
        isinstance(u, int) and not isinstance(u, bool) for u in path
    ):
        raise ValueError("`path` must be a list of vertex ids")
    if not isinstance(keys, list) or keys != [f"{a}-{b}" for a, b in pairwise(path)]:
        raise ValueError("`path_edges` does not follow `path`")
    missing = [k for k in keys if k not in edges]
    if missing:
        raise ValueError(f"path edge {missing[0]} has no record")


def _checked_top_values(m: dict[str, Any]) -> tuple[int, Any]:
    """``(total_env_steps, trained_env_steps)`` of the manifest ``m``, after checking those
    and its other top-level values' types; ValueError otherwise."""
    total = m.get("total_env_steps", 0)
    if not isinstance(total, int) or isinstance(total, bool) or total < 0:
        raise ValueError("`total_env_steps` must be an integer >= 0")
    for k, types in _TOP_TYPES.items():
        if k in m and (not isinstance(m[k], types) or isinstance(m[k], bool)):
            raise ValueError(f"`{k}` has the wrong type")
    trained = m.get("trained_env_steps")
    if trained is not None and not 0 <= trained <= total:
        raise ValueError("`trained_env_steps` must be between 0 and `total_env_steps`")
    for k in ("task_sha256", "env_sha256"):
        if k in m and not _is_sha(m[k]):
            raise ValueError(f"`{k}` is not a SHA-256 hex digest")
    rows = m.get("curve_rows")
    if rows is not None and (not isinstance(rows, int) or isinstance(rows, bool) or rows < 0):
        raise ValueError("`curve_rows` must be an integer >= 0")
    files = m.get("world_files")
    if files is not None and (
        not isinstance(files, dict)
        or len(files) > 1000
        or not all(isinstance(k, str) and (v == "" or _is_sha(v)) for k, v in files.items())
    ):
        raise ValueError("`world_files` must map paths to SHA-256 hex digests")
    return total, trained


@dataclass
class RunManifest:
    """Everything ``manifest.json`` says about a run."""

    name: str
    spec: str
    config: dict[str, Any]
    graph: dict[str, Any]
    env: dict[str, Any] = field(default_factory=dict)
    status: str = "running"
    created: str = ""
    versions: dict[str, str] = field(default_factory=dict)
    seed: int = 0
    method: str = DEFAULT_METHOD
    edges: dict[str, EdgeRecord] = field(default_factory=dict)
    path: list[int] | None = None
    total_env_steps: int = 0
    trained_env_steps: int | None = None
    """Env steps this run spent itself: ``total_env_steps`` less the steps of the edges it
    read from the edge store (counted in the total at their original cost); set by the
    methods that train edges (DiRL), absent elsewhere."""
    # set once training starts / ends (absent from the JSON while None)
    start_mode: str | None = None
    search_wall_s: float | None = None
    processed: list[int] | None = None
    path_edges: list[str] | None = None
    path_lower_bound: float | None = None
    method_data: dict[str, Any] = field(default_factory=dict)
    # SHA-256 of the run's own task.yaml and env.yaml (None in runs written before them)
    task_sha256: str | None = None
    env_sha256: str | None = None
    curve_rows: int | None = None
    world_files: dict[str, str] | None = None
    """sha256 of every file the env's kwargs name (``dirl_cli.envs.worldfiles``), at training:
    a run whose model file changed is refused; None for worlds that name no files."""
    """Rows in ``curve.jsonl`` when this record was written (a resume refuses a curve that
    has fewer: rows were lost); None in runs written before it was kept."""
    format: str = FORMAT

    @property
    def complete(self) -> bool:
        # a method whose policy follows a path (registry entry ``path``) needs one; any
        # other is complete once it says so
        if self.status != "complete":
            return False
        entry = METHODS.get(self.method)
        return bool(self.path) or entry is None or not entry.path

    def done_edges(self) -> int:
        return sum(1 for r in self.edges.values() if r.done)

    def sum_env_steps(self) -> int:
        return sum(r.env_steps for r in self.edges.values())

    def count_env_steps(self) -> None:
        """``total_env_steps`` from the edges; ``trained_env_steps`` without reused steps."""
        self.total_env_steps = self.sum_env_steps()
        self.trained_env_steps = self.total_env_steps - sum(
            r.reused_env_steps for r in self.edges.values()
        )

    def to_json(self) -> dict[str, Any]:
        """The manifest as written to ``manifest.json``."""
        out: dict[str, Any] = {
            "format": self.format,
            "name": self.name,
            "status": self.status,
            "created": self.created,
            "spec": self.spec,
            "config": self.config,
            "env": self.env,
            "graph": self.graph,
            "versions": self.versions,
            **({"task_sha256": self.task_sha256} if self.task_sha256 is not None else {}),
            **({"env_sha256": self.env_sha256} if self.env_sha256 is not None else {}),
            "seed": self.seed,
            "method": self.method,
            "edges": {k: r.to_json() for k, r in self.edges.items()},
            "path": self.path,
            "total_env_steps": self.total_env_steps,
            **(
                {"trained_env_steps": self.trained_env_steps}
                if self.trained_env_steps is not None
                else {}
            ),
        }
        for k in (
            "start_mode",
            "search_wall_s",
            "processed",
            "path_edges",
            "path_lower_bound",
            "curve_rows",
            "world_files",
        ):
            v = getattr(self, k)
            if v is not None:
                out[k] = v
        if self.method_data:
            out["method_data"] = self.method_data
        return out

    @classmethod
    def from_json(cls, m: Any, where: str | Path = "manifest.json") -> RunManifest:
        """Check and type a parsed ``manifest.json``; raises CheckpointError at ``where``."""
        if not isinstance(m, dict) or m.get("format") != FORMAT:
            got = m.get("format") if isinstance(m, dict) else None
            raise CheckpointError(f"{where}: unsupported run format {got!r} (expected {FORMAT!r})")
        for key in ("graph", "edges", "config", "spec"):
            if key not in m:
                raise CheckpointError(
                    f"{where}: manifest lacks `{key}`; the run directory is damaged"
                )
        try:
            return cls._typed(m)
        except ValueError as e:
            raise CheckpointError(f"{where}: {e}; the run directory is damaged") from None

    @classmethod
    def _typed(cls, m: dict[str, Any]) -> RunManifest:
        if (
            not isinstance(m["graph"], dict)
            or not isinstance(m["spec"], str)
            or not isinstance(m["config"], dict)
        ):
            raise ValueError("`graph`, `spec` or `config` has the wrong type")
        if not isinstance(m["edges"], dict):
            raise ValueError("`edges` must be a mapping of edge records")
        edges = {k: EdgeRecord.from_json(k, r) for k, r in m["edges"].items()}
        path, keys = m.get("path"), m.get("path_edges")
        if path is not None:
            _check_path(path, keys, edges)
        total, trained = _checked_top_values(m)
        method = m.get("method", DEFAULT_METHOD)
        data = m.get("method_data", {})
        if not isinstance(method, str) or not isinstance(data, dict):
            raise ValueError("`method` must be a name and `method_data` a mapping")
        return cls(
            name=m.get("name", ""),
            spec=m["spec"],
            config=m["config"],
            graph=m["graph"],
            env=m.get("env") or {},
            status=m.get("status", ""),
            created=m.get("created", ""),
            versions=m.get("versions") or {},
            seed=m.get("seed", 0),
            method=method,
            edges=edges,
            path=path,
            total_env_steps=total,
            trained_env_steps=trained,
            start_mode=m.get("start_mode"),
            search_wall_s=m.get("search_wall_s"),
            processed=m.get("processed"),
            path_edges=keys if path is not None else m.get("path_edges"),
            path_lower_bound=m.get("path_lower_bound"),
            method_data=data,
            task_sha256=m.get("task_sha256"),
            env_sha256=m.get("env_sha256"),
            curve_rows=m.get("curve_rows"),
            world_files=m.get("world_files"),
        )
