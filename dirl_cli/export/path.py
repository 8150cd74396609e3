"""What every export format needs from a loaded run: the path's stages, their target
programs and the manifest fields all formats share."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from dirl_cli.envs.abilities import has_discrete_actions
from dirl_cli.export.programs import UnsupportedAtom, pred_program
from dirl_cli.predicates.program import Expr, to_json
from dirl_cli.run import checkpoint as ck
from dirl_cli.spec.printer import to_text

EXPORT_FORMAT = "dirl-export/1"
MANIFEST_FILE = "manifest.json"

SWITCHING = (
    "Start at stage 0. At each step, first advance: if stage < num_stages and the target of "
    "the current stage holds at the observation (its value > 0), move to the next stage; the "
    "target of stage 0 may hold at once, a later stage's only after at least one step in that "
    "stage. Then act with the edge policy of the (new) stage; once stage == num_stages the "
    "path is complete and the action is zero."
)


@dataclass
class ExportedPath:
    """What every export needs from a loaded run: policies, programs, descriptions."""

    run: Any  # evaluate.LoadedRun
    stages: list[dict[str, Any]]  # one per path edge: edge, src, dst, target, safety, ...
    programs: list[Expr | None]  # target program of each stage (None: no primitive form)
    unsupported: list[UnsupportedAtom | None]
    obs_names: list[str] | None
    start_mode: str


def prepare(run: Any) -> ExportedPath:
    """Describe the run's path and compile its targets (unsupported ones are recorded)."""
    b = run.bound
    env = b.task.env
    graph = run.graph
    obs_dim = int(b.sim.obs_dim)
    stages, programs, unsupported = [], [], []
    for k, key in enumerate(run.path_edges):
        rec = run.record.edges[key]
        edge = graph.edge(rec.src, rec.dst)
        target = graph.target(edge)
        try:
            node = pred_program(target, b.fns, obs_dim, env.kind)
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
                "max_steps": rec.step_limit(b.task.train.steps_per_edge),
                "train_estimate": rec.estimate,
                "target_program": None if node is None else to_json(node),
            }
        )
    from dirl_cli.envs.abilities import ObservationNames, get

    named = get(b.sim, ObservationNames)
    names = None if named is None or named.obs_names is None else [str(x) for x in named.obs_names]
    mode = run.record.start_mode or ("restore" if b.sim.can_restore else "replay")
    return ExportedPath(run, stages, programs, unsupported, names, mode)


def common_manifest(ep: ExportedPath, fmt: str) -> dict[str, Any]:
    run = ep.run
    sim = run.bound.sim
    m = run.record
    return {
        "format": EXPORT_FORMAT,
        "export": fmt,
        "run": str(run.run_dir),
        "name": m.name,
        "spec": m.spec,
        "env": m.env,
        "start_mode": ep.start_mode,
        "path": list(run.path),
        "num_stages": len(ep.stages),
        "observation": {"dim": int(sim.obs_dim), "names": ep.obs_names},
        "action": {
            "dim": int(sim.act_dim),
            "low": np.asarray(sim.act_low, dtype=float).tolist(),
            "high": np.asarray(sim.act_high, dtype=float).tolist(),
            "complete": "zeros once the path is complete",
            **(
                {"discrete": "one score per action of the env's Discrete space: take the argmax"}
                if has_discrete_actions(sim)
                else {}
            ),
        },
        "switching": SWITCHING,
        "versions": ck.versions(),
    }
