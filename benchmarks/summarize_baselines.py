"""Table of baseline runs written by ``dirl_cli.methods.baselines --out DIR``.

    python benchmarks/summarize_baselines.py benchmarks/results/baselines_rooms9

Per run: final success on 1000 fresh rollouts (at H and at the task's eval horizon), the
env steps of the whole run, the first curve point (100 fresh rollouts each) at >= 0.7 and
>= 0.9 success, and the curve's success at DiRL's mean env steps for the task
(docs/benchmarks.md, largest k, 5 seeds), the equal-budget comparison.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

# docs/benchmarks.md: DiRL's mean env steps at the largest k (5 seeds), and its success
DIRL = {"phi2": (0.29e6, 1.000), "phi3": (0.49e6, 0.998), "phi5": (0.47e6, 0.997)}


def first_at(curve: list[dict], level: float) -> str:
    for p in curve:
        if p["success"] >= level:
            return f"{p['env_steps'] / 1e6:.2f} M"
    return "never"


def at_budget(curve: list[dict], steps: float) -> str:
    before = [p for p in curve if p["env_steps"] <= steps]
    return f"{before[-1]['success']:.2f}" if before else "-"


def main(root: str) -> None:
    print(
        "| run | final success (H / eval horizon) | env steps | >= 0.7 at | >= 0.9 at |"
        " curve at DiRL's steps (DiRL) |"
    )
    print("|---|---|---|---|---|---|")
    for d in sorted(p for p in Path(root).iterdir() if (p / "summary.json").exists()):
        s = json.loads((d / "summary.json").read_text())
        curve = [json.loads(x) for x in (d / "curve.jsonl").read_text().splitlines()]
        spec = Path(s["task"]).stem
        fin = " / ".join(
            f"{v['success']:.3f}" for _, v in sorted(s["final"].items(), key=lambda kv: int(kv[0]))
        )
        dirl = DIRL.get(spec)
        cmp = (
            f"{at_budget(curve, dirl[0])} ({dirl[1]:.3f} at {dirl[0] / 1e6:.2f} M)" if dirl else "-"
        )
        print(
            f"| {d.name} | {fin} | {s['env_steps'] / 1e6:.2f} M | {first_at(curve, 0.7)} |"
            f" {first_at(curve, 0.9)} | {cmp} |"
        )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "benchmarks/results/baselines_rooms9")
