"""The edge store on the shipped rooms tasks: phi1..phi5 of a world trained in order with one
store, against each task's cold run (no store), at the shipped budget.

    python benchmarks/store_sequence.py                       # the three rooms worlds, seed 0
    python benchmarks/store_sequence.py --worlds rooms16-open --seeds 0 1 --budget 30000

For each world and seed: every task's cold run (its env steps and judged success), then the
sequence phi1, phi2, ..., phi5 into one empty store (each run's trained_env_steps, what it
spent itself, and its judged success), and whether the sequence's phi5 is bit-identical to
phi5's cold run (path, every edge policy, states and log file, the judged curve row). One
markdown row per world and seed: the sequence's trained steps against phi5 alone, and
against the distinct edges of the five cold runs (each edge key's cost counted once: what
the sequence must train at least; 16-rooms phi5 contains phi1..phi4, 9-rooms phi1 and phi2
have edges phi5 does not).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def files(run: Path) -> dict[str, str]:
    return {
        str(p.relative_to(run)): hashlib.sha256(p.read_bytes()).hexdigest()
        for folder in ("edges", "states", "logs")
        for p in sorted((run / folder).glob("*"))
    }


def judged(run: Path) -> dict:
    row = json.loads((run / "curve.jsonl").read_text().splitlines()[0])
    return {k: row[k] for k in ("success", "episodes", "stage_reached")}


def one(world: str, seed: int, budget: int, tmp: Path) -> dict:
    from dirl_cli.lifecycle.train import override, train
    from dirl_cli.run.checkpoint import read_manifest
    from dirl_cli.store import EdgeStore
    from dirl_cli.task.config import load_task

    def task(i: int):
        return override(
            load_task(ROOT / "specs" / world / f"phi{i}.yaml"), seed=seed, episodes_per_edge=budget
        )

    cold, seq, distinct = {}, {}, {}
    for i in range(1, 6):
        m = train(task(i), tmp / f"cold{i}")
        cold[i] = {"steps": m.total_env_steps, **judged(tmp / f"cold{i}")}
        distinct.update({r.store_key: r.env_steps for r in m.edges.values()})
    store = EdgeStore(tmp / "store")
    for i in range(1, 6):
        m = train(task(i), tmp / f"seq{i}", store=store)
        seq[i] = {
            "trained": m.trained_env_steps,
            "total": m.total_env_steps,
            "reused_edges": sum(1 for r in m.edges.values() if r.reused_env_steps),
            **judged(tmp / f"seq{i}"),
        }
    same = (
        files(tmp / "seq5") == files(tmp / "cold5")
        and judged(tmp / "seq5") == judged(tmp / "cold5")
        and read_manifest(tmp / "seq5").path == read_manifest(tmp / "cold5").path
    )
    return {"world": world, "seed": seed, "budget": budget, "cold": cold, "sequence": seq,
            "distinct_edges": len(distinct), "distinct_steps": sum(distinct.values()),
            "phi5_bit_identical": same}  # fmt: skip


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--worlds", nargs="*", default=["rooms16-open", "rooms16-blocked", "rooms9"])
    ap.add_argument("--seeds", nargs="*", type=int, default=[0])
    ap.add_argument("--budget", type=int, default=30000, help="episodes per edge (shipped: 30000)")
    ap.add_argument("--out", type=Path, help="also write the rows as JSON lines here")
    args = ap.parse_args(argv)
    rows = []
    print("| world | seed | cold phi1..phi5 env steps (M) | sequence trained (M) | "
          "phi5 alone (M) | ratio | distinct edges of the five (M) | ratio | "
          "success cold = sequence | phi5 bit-identical |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for world in args.worlds:
        for seed in args.seeds:
            with tempfile.TemporaryDirectory(prefix="dirl-store-seq-") as tmp:
                r = one(world, seed, args.budget, Path(tmp))
            rows.append(r)
            cold = sum(c["steps"] for c in r["cold"].values())
            trained = sum(s["trained"] for s in r["sequence"].values())
            alone = r["cold"][5]["steps"]
            same_success = all(
                r["cold"][i]["success"] == r["sequence"][i]["success"] for i in range(1, 6)
            )
            union = r["distinct_steps"]
            print(f"| {world} | {seed} | {cold / 1e6:.2f} | {trained / 1e6:.3f} | "
                  f"{alone / 1e6:.3f} | {trained / alone:.3f} | {union / 1e6:.3f} "
                  f"({r['distinct_edges']}) | {trained / union:.3f} | {same_success} | "
                  f"{r['phi5_bit_identical']} |", flush=True)  # fmt: skip
    if args.out is not None:
        args.out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
