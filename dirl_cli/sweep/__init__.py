"""Sweeps: a grid of task x method x budget x seed, each job a normal run directory.

    jobs = plan_jobs([Path("specs/rooms9/phi1.yaml")], seeds=[0, 1], out=Path("D"))
    result = run_sweep(jobs, Path("D"), make_backend(None))

``OUT/`` holds ``runs/<job>/`` (a run directory like ``dirl train --out`` writes),
``jobs/<job>.json`` (the job's results row, written when it ends), ``results.csv`` (all
rows, rewritten after every job: see :mod:`dirl_cli.sweep.results`) and the plots
(:mod:`dirl_cli.sweep.plots`). A second sweep into the same ``OUT`` skips finished jobs
(row ``ok`` or ``no-path``) and resumes the others from their run directories.

``dirl sweep`` and the benchmark scripts are thin callers of :func:`plan_jobs` and
:func:`run_sweep`; so is a comparison of methods (``methods=[...]``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from dirl_cli.sweep.backends import Backend, make_backend
from dirl_cli.sweep.jobs import Job, is_finished, plan_jobs, read_row, run_job
from dirl_cli.sweep.results import FIELDS, read_csv, summary_markdown, write_csv

__all__ = [
    "FIELDS",
    "Job",
    "Progress",
    "SweepResult",
    "make_backend",
    "plan_jobs",
    "read_csv",
    "run_job",
    "run_sweep",
    "summary_markdown",
]

RESULTS = "results.csv"


@dataclass
class Progress:
    """Where a sweep stands: ``done`` counts finished jobs, failed ones included."""

    total: int
    skipped: int = 0
    done: int = 0
    failed: int = 0
    slots: int = 1

    @property
    def running(self) -> int:
        """Jobs handed to a backend slot and not yet back."""
        return min(self.slots, self.total - self.done)


@dataclass
class SweepResult:
    rows: list[dict[str, Any]]
    skipped: int
    csv: Path
    plots: list[Path] = field(default_factory=list)
    note: str | None = None
    """Why no plots were drawn (matplotlib missing), in one line; None otherwise."""

    @property
    def failed(self) -> list[dict[str, Any]]:
        return [r for r in self.rows if r["status"] != "ok"]


def _pending(job: Job) -> dict[str, Any]:
    row = {k: "" for k in FIELDS}
    row.update(
        task=job.task,
        method=job.method,
        seed=job.seed,
        budget=job.budget,
        status="pending",
        run_dir=job.run_dir,
        env=job.env,
        edges=job.edges,
    )
    return row


def run_sweep(
    jobs: list[Job],
    out: Path,
    backend: Backend,
    *,
    on_job: Callable[[Job, dict[str, Any], Progress], None] | None = None,
    plots: bool = True,
    keep: list[dict[str, Any]] | None = None,
) -> SweepResult:
    """Run every job not yet finished on ``backend``; returns all rows in grid order.

    ``keep``: rows of other runs (an earlier sweep into the same ``out``) that
    ``OUT/results.csv`` keeps ahead of this sweep's; they are not in the result.

    ``on_job(job, row, progress)`` hears of each job that ends (skipped jobs are counted in
    ``progress.skipped`` and ``progress.done`` from the start)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    ids = [j.id for j in jobs]
    if len(set(ids)) != len(ids):
        raise ValueError("two jobs share a run directory")
    rows: dict[str, dict[str, Any]] = {}
    todo: list[Job] = []
    for j in jobs:
        row = read_row(j) if is_finished(j) else None
        rows[j.id] = row if row is not None else _pending(j)
        if row is None:
            todo.append(j)
    prog = Progress(total=len(jobs), slots=max(1, backend.slots))
    prog.skipped = prog.done = len(jobs) - len(todo)
    prog.failed = sum(r["status"] != "ok" for r in rows.values() if r["status"] != "pending")
    csv_path = out / RESULTS
    keep = list(keep or [])
    write_csv(csv_path, keep + [rows[i] for i in ids])
    try:
        for job, row in backend.run(todo):
            rows[job.id] = row
            prog.slots = max(1, backend.slots)  # a cluster's size is known once joined
            prog.done += 1
            prog.failed += row["status"] != "ok"
            write_csv(csv_path, keep + [rows[i] for i in ids])
            if on_job is not None:
                on_job(job, row, prog)
    finally:
        backend.close()
    ordered = [rows[i] for i in ids]
    written: list[Path] = []
    note = None
    if plots and any(r["status"] != "pending" for r in ordered):
        from dirl_cli.core.extras import plots_skipped

        note = plots_skipped()
        if note is None:
            from dirl_cli.sweep.plots import write_plots

            written = write_plots(ordered, out)
    return SweepResult(ordered, prog.skipped, csv_path, written, note)
