"""Keep the raw runs of `dirl compare` directories in one small folder (no weights).

    python benchmarks/rerun_keep.py OUT SRC [SRC ...]

Each SRC is a `dirl compare --out` directory. For every row of its results.csv the run's
resolved settings (task.yaml, env.yaml), manifest.json (gzipped) and curve.jsonl are copied to
OUT/<env>/<task>/<method>/s<seed>[/k<k>] (k for DiRL, one run per episodes-per-edge budget);
weights, ARS states, checkpoints and logs are not, except the option logs (logs/*.jsonl, gzipped) of
an R-avi run whose row says 0 env steps (R-avi code before it recorded the steps of a run that
finished no round inside its budget): the logs show what it spent. The task files the
runs were resolved from go to OUT/tasks/<env>/<task>.yaml. OUT/results.csv and
OUT/curves.csv are the SRC tables merged, their `run_dir` rewritten relative to OUT. A run
found in two SRC folders (a comparison folder that started from another's tables, or DiRL
run again where a later comparison needed its budget) is kept once, from the first SRC,
after checking that both copies counted the same env steps and success; a mismatch
stops the script. benchmarks/rerun_tables.py reads OUT.
"""

from __future__ import annotations

import csv
import shutil
import sys
from pathlib import Path

KEPT = ("task.yaml", "env.yaml", "curve.jsonl")
ZIPPED = ("manifest.json",)


def gzip_copy(src: Path, dest: Path) -> None:
    """``dest`` = gzip of ``src``, the same bytes on every run (no name, mtime 0)."""
    import gzip

    with open(dest, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", filename="", mtime=0) as z:
        z.write(src.read_bytes())


def kept_dir(row: dict[str, str]) -> str:
    env, task = row["task"].split("/", 1)
    parts = [env, task, row["method"], f"s{row['seed']}"]
    if row["method"] == "dirl":
        parts.append(f"k{row['budget']}")
    return "/".join(parts)


def read(path: Path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, newline="", encoding="utf-8") as f:
        reader = csv.DictReader(f)
        return list(reader.fieldnames or []), list(reader)


def write(path: Path, fields: list[str], rows: list[dict[str, str]]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=fields, lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


def keep_run(run: Path, out: Path, key: str, r: dict[str, str]) -> None:
    """Copy one run's kept files to OUT/key, and its task file to OUT/tasks once."""
    import json

    import yaml

    dest = out / key
    dest.mkdir(parents=True, exist_ok=True)
    for name in KEPT:
        if (run / name).is_file():
            shutil.copyfile(run / name, dest / name)
    for name in ZIPPED:
        if (run / name).is_file():
            gzip_copy(run / name, dest / f"{name}.gz")
    ravi_nothing = (  # R-avi code before it recorded the steps of a run without a round
        r["status"] == "no-path" and r["method"].startswith("ravi")
        and int(r["env_steps"] or 0) == 0
    )  # fmt: skip
    if ravi_nothing and (run / "logs").is_dir():
        (dest / "logs").mkdir(exist_ok=True)
        for log in sorted((run / "logs").glob("*.jsonl")):
            gzip_copy(log, dest / "logs" / f"{log.name}.gz")
    manifest = run / "manifest.json"
    if manifest.is_file():
        cfg = json.loads(manifest.read_text(encoding="utf-8")).get("config", {})
        task_file = Path(cfg.get("task_file", ""))
        env, task = r["task"].split("/", 1)
        tdest = out / "tasks" / env / f"{task}.yaml"
        if task_file.is_file() and not tdest.is_file():
            tdest.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(task_file, tdest)
            yaml.safe_load(tdest.read_text(encoding="utf-8"))  # a task file, not garbage


def main(out: Path, sources: list[Path]) -> None:
    out.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, str]] = {}
    curves: dict[str, list[dict[str, str]]] = {}
    rfields = cfields = None
    for src in sources:
        rfields, rows = read(src / "results.csv")
        cfields, crows = read(src / "curves.csv")
        by_run: dict[str, list[dict[str, str]]] = {}
        for c in crows:
            by_run.setdefault(c["run_dir"], []).append(c)
        for r in rows:
            if r["status"] == "pending":
                sys.exit(f"{src}: {r['run_dir']} is still pending; keep finished comparisons only")
            key = kept_dir(r)
            if key in results:
                old = results[key]
                same = all(old[c] == r[c] for c in ("env_steps", "success", "status"))
                if not same:
                    sys.exit(f"{key}: {src} differs from the first copy ({r} vs {old})")
                continue
            keep_run(Path(r["run_dir"]), out, key, r)
            results[key] = r | {"run_dir": key}
            curves[key] = [c | {"run_dir": key} for c in by_run.get(r["run_dir"], [])]
    if rfields is None or cfields is None:
        sys.exit("no comparison directory given")
    order = sorted(
        results, key=lambda k: [int(p[1:]) if p[1:].isdigit() else p for p in k.split("/")]
    )
    write(out / "results.csv", rfields, [results[k] for k in order])
    write(out / "curves.csv", cfields, [c for k in order for c in curves[k]])
    size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    print(f"{len(results)} runs kept in {out} ({size / 1e6:.2f} MB)")


if __name__ == "__main__":
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    main(Path(sys.argv[1]), [Path(p) for p in sys.argv[2:]])
