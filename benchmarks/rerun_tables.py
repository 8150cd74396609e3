"""The tables and figures of docs/benchmarks.md "The comparison rerun (issue 20)", from the
kept raw runs alone (benchmarks/rerun_keep.py wrote them).

    python benchmarks/rerun_tables.py benchmarks/results/rerun-issue20 [--figures DIR]

Prints markdown. For the folder (the equal-budget runs, `--budget auto:1`) and for every
subfolder with its own results.csv (the references' budgets): one row per task and method
(DiRL at its largest k): seeds; final success mean (min) over seeds (the sweep's evaluation:
the task's 1000 fresh rollouts at its eval horizon; a run that returned no policy is 0 and
counted as `no path`; a method that refuses the task is `refused`); mean env steps; their
ratio to DiRL's mean env steps at its largest k (the main folder's DiRL runs; mean, and the
range over seeds); the env steps at which each run's curve first reaches 0.7 (mean over the
seeds that do; DiRL: its final evaluation at its steps); and the mean over the method's
runs of each run's curve read as a step function at DiRL's mean steps (a run holds its last
point's value after it; a run without a policy is 0). An R-avi run that finished no round
inside its budget returned no policy; its row records the env steps it spent (code before
the fix of that: 0, and its steps are read from its kept option logs, "n from logs"). Then
DiRL at every k, and the spread of every equal-budget run's env steps around DiRL's (those
without a policy included), naming the runs outside [0.98, 1] by task and method. With
--figures, dirl compare's figure per environment (compare-<env>.png) into DIR (a
subfolder's into DIR/<subfolder>).
"""

from __future__ import annotations

import argparse
import json
import statistics as st
from collections import defaultdict
from pathlib import Path

from dirl_cli.sweep.compare import mean_curve, read_curves
from dirl_cli.sweep.results import read_csv

HEAD = (
    "| task | method | seeds | final success mean (min) | env steps | ratio to DiRL's steps"
    " (range) | first >= 0.7 at (seeds) | curve at DiRL's steps |"
)
HEAD_K = "| task | DiRL k | seeds | final success mean (min) | no path | env steps mean (range) |"


def _m(x: float) -> str:
    return f"{x / 1e6:.2f} M"


def dirl_reference(results: list[dict], task: str) -> tuple[int, float] | None:
    """DiRL's (largest k, mean env steps there) for ``task``: the budget auto:1 used."""
    runs = [r for r in results if r["task"] == task and r["method"] == "dirl"]
    runs = [r for r in runs if r["status"] in ("ok", "no-path")]
    if not runs:
        return None
    k = max(int(r["budget"]) for r in runs)
    return k, st.mean(float(r["env_steps"]) for r in runs if int(r["budget"]) == k)


def logged_steps(folder: Path, row: dict) -> int:
    """The env steps an R-avi run that finished no round spent, from its option logs. A log
    holds one or more trainings of its option (the iteration count starts again at each):
    each one's last count, summed over the trainings and options."""
    import gzip

    total = 0
    for log in sorted((folder / row["run_dir"] / "logs").glob("*.jsonl.gz")):
        prev = None
        for line in gzip.decompress(log.read_bytes()).decode("utf-8").splitlines():
            point = json.loads(line)
            if prev is not None and point["iteration"] <= prev["iteration"]:
                total += int(prev["env_steps"])
            prev = point
        total += int(prev["env_steps"]) if prev else 0
    return total


def success(r: dict) -> float:
    return float(r["success"] or 0) if r["status"] == "ok" else 0.0


def first_and_at(
    rs: list[dict], steps: list[float], curves: list[dict], dx: float | None
) -> tuple[str, str]:
    """A baseline's "first >= 0.7 at (seeds)" and "curve at DiRL's steps" cells; a run
    without a curve (no policy) is 0 up to its steps."""
    dirs = {r["run_dir"] for r in rs}
    runs: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for c in curves:
        if c["run_dir"] in dirs and c["kind"] == "curve":
            runs[c["run_dir"]].append((float(c["env_steps"]), float(c["success"])))
    for r, s in zip(rs, steps, strict=True):
        runs.setdefault(r["run_dir"], [(s, 0.0)])
    firsts = [min((x for x, y in p if y >= 0.7), default=None) for p in runs.values()]
    hit = [x for x in firsts if x is not None]
    first = f"{_m(st.mean(hit))} ({len(hit)}/{len(rs)})" if hit else "never"
    at = ""
    if dx and runs:
        _, mean, _ = mean_curve(list(runs.values()), at=dx)
        at = f"{mean[0]:.2f}"
    return first, at


def method_rows(
    folder: Path, dirl_results: list[dict], env: str
) -> tuple[list[str], list[str], list]:
    """``env``'s main table lines, DiRL's per-k lines, and (run, steps, ratio) of every
    baseline run that returned a policy or recorded the steps it spent without one."""
    results = [r for r in read_csv(folder / "results.csv") if r["env"] == env]
    curves = read_curves(folder / "curves.csv")
    tasks = sorted({r["task"] for r in results}, key=lambda t: (t.split("/")[0], t))
    table, per_k, ratios = [], [], []
    for task in tasks:
        ref = dirl_reference(dirl_results, task)
        dx = ref[1] if ref else None
        for method in sorted({r["method"] for r in results if r["task"] == task}):
            rs = [r for r in results if r["task"] == task and r["method"] == method]
            if method == "dirl" and ref:
                rs = [r for r in rs if int(r["budget"]) == ref[0]]
            if all(r["status"] == "refused" for r in rs):
                table.append(f"| {task} | {method} | {len(rs)} | refused | | | | |")
                continue
            bad = [r for r in rs if r["status"] not in ("ok", "no-path")]
            if bad:
                raise SystemExit(f"{folder}: {bad[0]['run_dir']} has status {bad[0]['status']}")
            succ = [success(r) for r in rs]
            unrecorded = [
                r for r in rs if method != "dirl" and r["status"] == "no-path"
                and int(r["env_steps"]) == 0
            ]  # fmt: skip
            steps = [
                float(logged_steps(folder, r) if r in unrecorded else r["env_steps"]) for r in rs
            ]
            nopath = sum(r["status"] == "no-path" for r in rs)
            fin = f"{st.mean(succ):.3f} ({min(succ):.3f})" + (f", {nopath} no path" * bool(nopath))
            ratio = ""
            if dx:
                rr = [s / dx for s in steps]
                ratio = f"{st.mean(rr):.3f} ({min(rr):.3f}-{max(rr):.3f})"
                if method != "dirl":  # a run without a policy counts when it recorded its steps
                    ratios += [(r, s, x) for r, s, x in zip(rs, steps, rr, strict=True)
                               if r["status"] == "ok" or r not in unrecorded]  # fmt: skip
            if method == "dirl":
                hit = [s for s, y in zip(steps, succ, strict=True) if y >= 0.7]
                first = f"{_m(st.mean(hit))} ({len(hit)}/{len(rs)})" if hit else "never"
                at = f"{st.mean(succ):.2f} (its own)"
            else:
                first, at = first_and_at(rs, steps, curves, dx)
            mark = f" ({len(unrecorded)} from logs)" if unrecorded else ""
            table.append(
                f"| {task} | {method} | {len(rs)} | {fin} | {_m(st.mean(steps))}{mark} | {ratio}"
                f" | {first} | {at} |"
            )
        dirl = [r for r in results if r["task"] == task and r["method"] == "dirl"]
        for k in sorted({int(r["budget"]) for r in dirl}):
            rs = [r for r in dirl if int(r["budget"]) == k]
            succ = [success(r) for r in rs]
            steps = [float(r["env_steps"]) for r in rs]
            per_k.append(
                f"| {task} | {k} | {len(rs)} | {st.mean(succ):.3f} ({min(succ):.3f})"
                f" | {sum(r['status'] == 'no-path' for r in rs)}"
                f" | {_m(st.mean(steps))} ({_m(min(steps))}-{_m(max(steps))}) |"
            )
    return table, per_k, ratios


def report(folder: Path, dirl_results: list[dict], equal: bool) -> str:
    out: list[str] = []
    ratios: list = []
    for env in sorted({r["env"] for r in read_csv(folder / "results.csv")}, key=env_order):
        table, per_k, more = method_rows(folder, dirl_results, env)
        ratios += more
        out += [f"### {env}", "", HEAD, "|---" * 8 + "|", *table, ""]
        if per_k:
            out += [HEAD_K, "|---" * 6 + "|", *per_k, ""]
    if equal and ratios:
        xs = [x for _, _, x in ratios]
        nopol = sum(r["status"] != "ok" for r, _, _ in ratios)
        out += [
            f"Every baseline run's env steps / DiRL's: {min(xs):.4f} to {max(xs):.4f}"
            f" ({len(xs)} runs, {nopol} of them without a policy).",
        ]
        outside: dict[tuple[str, str], list[tuple[float, float]]] = defaultdict(list)
        for r, s, x in ratios:
            if not 0.98 <= x <= 1.00001:  # the budget is DiRL's mean rounded: 1 step over
                outside[(r["task"], r["method"])].append((s, x))
        for (task, method), sx in outside.items():
            steps, xs = [s for s, _ in sx], [x for _, x in sx]
            out.append(
                f"- outside [0.98, 1]: {task} {method}, {len(sx)} runs,"
                f" {int(min(steps)):,}-{int(max(steps)):,} env steps ({min(xs):.4f}-{max(xs):.4f})"
            )
    return "\n".join(out)


def throughput(folder: Path) -> str:
    """Median env steps per second of training (env steps / train wall) per env and
    method, over the runs that returned a policy: what made the rest of the grid
    unaffordable on the machine of the time (load-dependent; the README names it)."""
    by: dict[tuple[str, str], list[float]] = defaultdict(list)
    for r in read_csv(folder / "results.csv"):
        if r["status"] == "ok" and float(r["train_wall_s"] or 0) > 0:
            by[(r["env"], r["method"])].append(float(r["env_steps"]) / float(r["train_wall_s"]))
    out = ["| env | method | runs | env steps per second of training (median) |", "|---" * 4 + "|"]
    for (env, method), xs in sorted(by.items(), key=lambda kv: (env_order(kv[0][0]), kv[0][1])):
        out.append(f"| {env} | {method} | {len(xs)} | {st.median(xs):,.0f} |")
    return "\n".join(out)


def env_order(env: str) -> tuple[int, str]:
    """rooms9 before rooms16-*: by the number in the name, then the name."""
    digits = "".join(c for c in env if c.isdigit())
    return (int(digits) if digits else 0, env)


def folders(root: Path) -> list[Path]:
    return [root, *sorted(p.parent for p in root.glob("*/results.csv"))]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", type=Path)
    ap.add_argument("--figures", type=Path, help="write compare-<env>.png here")
    a = ap.parse_args()
    dirl_results = [r for r in read_csv(a.folder / "results.csv") if r["method"] == "dirl"]
    for f in folders(a.folder):
        name = f.relative_to(a.folder).as_posix()
        print(f"## {'equal budgets (auto:1)' if name == '.' else name}\n")
        print(report(f, dirl_results, equal=name == ".") + "\n")
        print(throughput(f) + "\n")
        if a.figures:
            from dirl_cli.sweep.compare import write_compare_plots

            where = a.figures if name == "." else a.figures / name
            for p in write_compare_plots(read_curves(f / "curves.csv"), where):
                print(f"figure: {p}")


if __name__ == "__main__":
    main()
