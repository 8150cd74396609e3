"""PickAndPlace, then PickAndPlaceStatic with the same edge store, then PickAndPlaceStatic
cold: the two tasks share their first three edges (NearObj; HoldingObj; LiftedObj).

    python benchmarks/store_fetch_pair.py K N OUT    # K episodes per edge, N estimate and
                                                     # eval episodes; OUT: a new folder

One JSON line per run (path, env steps, trained_env_steps, per edge [successes, episodes,
env_steps, reused_env_steps, key prefix], judged success, wall), then whether the warm and
cold PickAndPlaceStatic runs hold the same edge weights and states.
"""

import dataclasses
import hashlib
import json
import sys
import time
from pathlib import Path

from dirl_cli.core.errors import TrainingError
from dirl_cli.lifecycle.train import override, train
from dirl_cli.store import EdgeStore
from dirl_cli.task.config import load_task

ROOT = Path(__file__).resolve().parents[1]


def task(name, K, N):
    t = override(load_task(ROOT / "specs" / "fetch" / f"{name}.yaml"), episodes_per_edge=K)
    return dataclasses.replace(
        t,
        train=dataclasses.replace(t.train, estimate_episodes=N),
        eval=dataclasses.replace(t.eval, episodes=N),
    )


def files(run):  # a TD3 log's rows carry timings (sim_s, train_s, wall_s): logs left out
    return {
        str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
        for f in ("edges", "states")
        for p in sorted((run / f).glob("*"))
    }


def main(argv):
    K, N, out = int(argv[0]), int(argv[1]), Path(argv[2])
    out.mkdir(parents=True, exist_ok=True)
    store = EdgeStore(out / "store")
    for label, name, st in (
        ("pp", "pick-and-place", store),
        ("static-warm", "pick-and-place-static", store),
        ("static-cold", "pick-and-place-static", None),
    ):
        t0 = time.perf_counter()
        try:
            m = train(task(name, K, N), out / label, store=st)
        except TrainingError as e:
            print(label, "no path:", str(e).splitlines()[0][:200])
            from dirl_cli.run.checkpoint import read_manifest

            m = read_manifest(out / label)
        wall = time.perf_counter() - t0
        row = (
            json.loads((out / label / "curve.jsonl").read_text().splitlines()[0])
            if (out / label / "curve.jsonl").exists()
            else {}
        )
        print(
            json.dumps(
                {
                    "run": label,
                    "path": m.path,
                    "total": m.total_env_steps,
                    "trained": m.trained_env_steps,
                    "edges": {
                        k: [
                            r.successes,
                            r.episodes,
                            r.env_steps,
                            r.reused_env_steps,
                            r.store_key[:12],
                        ]
                        for k, r in m.edges.items()
                    },
                    "success": row.get("success"),
                    "wall_s": round(wall, 1),
                }
            ),
            flush=True,
        )
    print(
        "static warm == cold weights and states:",
        files(out / "static-warm") == files(out / "static-cold"),
    )


if __name__ == "__main__":
    main(sys.argv[1:])
