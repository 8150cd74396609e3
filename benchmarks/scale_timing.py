"""Whole-process wall times, interleaved so that a busy shared machine hits every variant alike.

    python benchmarks/scale_timing.py startup --before /tmp/dirl-before --repeats 5
    python benchmarks/scale_timing.py workers --repeats 5

``startup``: ``dirl train specs/rooms9/phi5.yaml`` and ``dirl --help`` of this tree against
another checkout (``--before``, e.g. ``git archive <commit>`` unpacked), same interpreter;
``workers``: ``dirl train specs/rooms16-blocked/phi3.yaml`` with ``--workers 1`` and ``2``.
Each repeat runs every variant once, in turn; the medians and the median of the per-repeat
ratios are printed (and written as JSON with ``--json``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics as st
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def wall(cmd: list[str], tree: Path) -> float:
    """Seconds of ``cmd`` run in ``tree`` (``python -m`` puts the working directory first
    on sys.path, so the tree must be the working directory, not only PYTHONPATH)."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    cwd = tree
    t0 = time.perf_counter()
    subprocess.run(cmd, cwd=cwd, env=env, check=True, capture_output=True)
    return time.perf_counter() - t0


def dirl(*args: str) -> list[str]:
    return [sys.executable, "-m", "dirl_cli", *args]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("what", choices=["startup", "workers"])
    ap.add_argument("--before", type=Path, help="the other tree (startup)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    times: dict[str, list[float]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeats):
            if args.what == "startup":
                if args.before is None:
                    ap.error("startup needs --before")
                for name, tree in (("before", args.before), ("after", ROOT)):
                    out = Path(tmp) / f"{name}-{i}"
                    task = "specs/rooms9/phi5.yaml"
                    times.setdefault(f"train {name}", []).append(
                        wall(dirl("train", task, "--out", str(out), "-q"), tree)
                    )
                    times.setdefault(f"help {name}", []).append(wall(dirl("--help"), tree))
            else:
                for w in (1, 2):
                    out = Path(tmp) / f"w{w}-{i}"
                    cmd = dirl("train", "specs/rooms16-blocked/phi3.yaml", "--workers", str(w))
                    times.setdefault(f"workers {w}", []).append(
                        wall([*cmd, "--out", str(out), "-q"], ROOT)
                    )
            print(
                f"repeat {i + 1}: " + ", ".join(f"{k} {v[-1]:.2f} s" for k, v in times.items()),
                flush=True,
            )
    pairs = (
        [("train after", "train before"), ("help after", "help before")]
        if args.what == "startup"
        else [("workers 2", "workers 1")]
    )
    report = {"times_s": times, "median_s": {k: st.median(v) for k, v in times.items()}}
    for a, b in pairs:
        ratios = [x / y for x, y in zip(times[a], times[b], strict=True)]
        report[f"{a} / {b}"] = {"median_ratio": st.median(ratios), "ratios": ratios}
    for k, v in report["median_s"].items():
        print(f"median {k}: {v:.2f} s")
    for a, b in pairs:
        r = report[f"{a} / {b}"]
        print(
            f"{a} / {b}: median ratio {r['median_ratio']:.3f} (per repeat: "
            + ", ".join(f"{x:.2f}" for x in r["ratios"])
            + ")"
        )
    if args.json:
        args.json.write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
