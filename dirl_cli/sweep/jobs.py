"""Sweep jobs: one (task, method, seed, budget) each, trained and evaluated in a run directory.

A job is a plain, picklable description (:class:`Job`); :func:`run_job` does the work in
whatever process the backend chose and returns one results row (a dict of
:data:`~dirl_cli.sweep.results.FIELDS`). It never raises for a job that goes wrong: a
search that finds no path is a ``no-path`` row, a method that refuses the task before
training (nothing saved) a ``refused`` row with its reason, anything else a ``crashed`` row
with the error, so one bad job never stops a sweep.

Resuming is the run directory's own: a job whose directory holds a run that is not
complete continues it with ``train(resume=True)`` (saved edges are kept), a complete run
is only evaluated, and a job whose row file (``OUT/jobs/<id>.json``) says ``ok`` or
``no-path`` is finished and skipped by the engine.
"""

from __future__ import annotations

import json
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import DirlError, UsageError

FINISHED = ("ok", "no-path", "refused")
"""Row statuses that a rerun would only repeat (a no-path search is deterministic, and so
is a method's refusal of a task, e.g. R-avi's of overlapping regions)."""

EVAL_SEED_BASE = 1000
"""Evaluation rollouts of seed s use seed 1000 + s (fresh starts, never the training ones)."""


@dataclass(frozen=True)
class Job:
    """One cell of a sweep grid."""

    task_file: str
    task: str  # the task's label in the results, e.g. rooms9/phi1
    env: str
    method: str
    seed: int
    budget: int  # train.episodes_per_edge
    run_dir: str
    row_file: str
    eval_episodes: int
    edges: int
    workers: int = 1
    env_steps: int | None = None
    """A method's budget in env steps (``train.<method>.env_steps``: SPECTRL, TLTL, QRM,
    CRM, HRM, R-avi)."""
    store: str | None = None
    """The edge store folder (absolute; a shared path on a Ray cluster) of a method that
    uses one (DiRL); None: none. Jobs that need the same edge train it once."""
    tensorboard: str | None = None
    """``--tensorboard DIR`` (absolute): the job writes its curves as TensorBoard event files
    in ``DIR/<job id>`` while it trains; None: none."""

    @property
    def id(self) -> str:
        return Path(self.row_file).stem


def task_label(path: Path) -> str:
    """``specs/rooms9/phi1.yaml`` -> ``rooms9/phi1`` (the folder and the file stem)."""
    path = Path(path)
    return f"{path.parent.name}/{path.stem}" if path.parent.name else path.stem


def _check_grid(task_files, seeds, budgets, methods, eval_episodes) -> None:
    """The grid's own arguments: present, in range, no value twice."""
    from dirl_cli.core.limits import MAX_SEED

    if not task_files:
        raise UsageError("give at least one task file")
    if not seeds:
        raise UsageError("--seeds needs at least one seed")
    for name, vals in (("--seeds", seeds), ("--budgets", budgets or [])):
        if len(set(vals)) != len(vals):
            raise UsageError(f"{name} repeats a value")
    if methods is not None and len(set(methods)) != len(methods):
        raise UsageError("--methods repeats a method")
    if eval_episodes is not None and eval_episodes < 1:
        raise UsageError("--eval-episodes must be at least 1")
    bad = [x for x in seeds if not 0 <= x <= MAX_SEED]
    if bad:
        raise UsageError(
            f"--seeds: {bad[0]} is not a seed (0 to 2**63 - 1, as `dirl train --seed`)"
        )
    resolved = [Path(f).resolve() for f in task_files]
    for i, f in enumerate(resolved):
        if f in resolved[:i]:
            raise UsageError(f"{task_files[i]}: the same task file is given twice")


def plan_jobs(
    task_files: list[Path],
    seeds: list[int],
    out: Path,
    *,
    budgets: list[int] | None = None,
    methods: list[str] | None = None,
    eval_episodes: int | None = None,
    workers: int = 1,
    env_steps: int | dict[str, int] | None = None,
    store: Path | str | None = None,
    tensorboard: Path | str | None = None,
) -> list[Job]:
    """The grid task x method x budget x seed, in that order (each task file is loaded and
    checked first, so a bad file fails the sweep before any job starts). ``budgets`` None:
    each task's own ``train.episodes_per_edge``; ``methods`` None: each task's own method.
    ``env_steps``: the budget in env steps of every method that has one (``env_steps`` in
    its settings: SPECTRL, TLTL, QRM, CRM, HRM, R-avi), one for all tasks or one per task
    label (a task left out keeps its method's own); the job's name then ends in
    ``-b<steps>``. ``store``: the edge store folder of the jobs whose method uses one.
    ``tensorboard``: the folder every job writes its TensorBoard run into."""
    from dirl_cli.core.registry import method_entry
    from dirl_cli.lifecycle.train import override
    from dirl_cli.task.bind import task_graph
    from dirl_cli.task.config import load_task

    _check_grid(task_files, seeds, budgets, methods, eval_episodes)
    out = Path(out).resolve()  # Ray workers (on other nodes, too) need paths that mean the same
    jobs: list[Job] = []
    labels: dict[str, Path] = {}
    for f in task_files:
        task = load_task(f)
        label = task_label(f)
        if labels.setdefault(label, Path(f)) != Path(f):
            raise DirlError(f"{f}: two task files have the label {label!r}; rename one")
        edges = len(task_graph(task).edges)
        for method in methods or [task.train.method]:
            for budget in budgets or [task.train.episodes_per_edge]:
                for seed in seeds:
                    t = override(task, seed=seed, episodes_per_edge=budget, method=method)
                    cap = env_steps.get(label) if isinstance(env_steps, dict) else env_steps
                    steps = cap if has_env_steps(t) else None
                    if seed == max(seeds):  # the other seeds' runs differ in the seed alone
                        check_saved_task(with_env_steps(t, steps), eval_episodes, f)
                    cap = "" if steps is None else f"-b{steps}"
                    jid = f"{label.replace('/', '-')}-{method}-k{budget}{cap}-s{seed}"
                    jobs.append(
                        Job(
                            task_file=str(Path(f).resolve()),
                            task=label,
                            env=task.env_path.stem,
                            method=method,
                            seed=seed,
                            budget=t.train.episodes_per_edge,
                            run_dir=str(out / "runs" / jid),
                            row_file=str(out / "jobs" / f"{jid}.json"),
                            eval_episodes=eval_episodes or t.eval.episodes,
                            edges=edges,
                            workers=workers,
                            env_steps=steps,
                            store=(
                                str(Path(store).expanduser().resolve())
                                if store is not None and method_entry(method).edge_store
                                else None
                            ),
                            tensorboard=(
                                None
                                if tensorboard is None
                                else str(Path(tensorboard).expanduser().resolve())
                            ),
                        )
                    )
    return jobs


def check_saved_task(task: Any, eval_episodes: int | None, task_file: Path) -> None:
    """The task.yaml a job's run would write loads back: its settings, with this command's
    seed, budget, method, env steps and eval episodes, are within the ranges ``dirl train``
    declares (else the job would train to the end and its run refuse its own task.yaml)."""
    import dataclasses
    import tempfile

    from dirl_cli.core.errors import LocatedError
    from dirl_cli.lifecycle.train import resolved_task_yaml
    from dirl_cli.task.config import load_task

    if eval_episodes is not None:
        task = dataclasses.replace(
            task, eval=dataclasses.replace(task.eval, episodes=eval_episodes)
        )
    with tempfile.TemporaryDirectory(prefix="dirl-check-") as tmp:
        saved = Path(tmp) / "task.yaml"
        saved.write_text(resolved_task_yaml(task), encoding="utf-8")
        (Path(tmp) / "env.yaml").write_text(
            task.env_path.read_text(encoding="utf-8"), encoding="utf-8"
        )
        try:
            load_task(saved)
        except LocatedError as e:
            raise UsageError(
                f"{task_file}: with method {task.train.method}, budget "
                f"{task.train.episodes_per_edge}, seed {task.seed}"
                + ("" if eval_episodes is None else f", {eval_episodes} eval episodes")
                + f" the run's task would be refused: {e.reason} (check the command's options)"
            ) from None


def has_env_steps(task: Any) -> bool:
    """Whether the task's method takes a budget in env steps (its registry entry)."""
    from dirl_cli.core.registry import method_entry

    return method_entry(task.train.method).budget == "env_steps"


def with_env_steps(task: Any, env_steps: int | None) -> Any:
    """The task with its method's env-step budget set (unchanged without one): the
    settings' ``budgeted(env_steps)`` (:class:`~dirl_cli.core.registry.BudgetedSettings`;
    QRM/CRM/HRM: a curve point every 1/15 of the budget; R-avi: the budget, not the round
    count, ends the run; SPECTRL, TLTL: just ``env_steps``)."""
    if env_steps is None or not has_env_steps(task):
        return task
    import dataclasses

    from dirl_cli.core.registry import BudgetedSettings

    cfg: BudgetedSettings = task.method_config
    return dataclasses.replace(task, method_config=cfg.budgeted(env_steps))


def read_row(job: Job) -> dict[str, Any] | None:
    """The job's saved row, or None when it has none (or an unreadable one)."""
    p = Path(job.row_file)
    try:
        row = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return row if isinstance(row, dict) and row.get("run_dir") == job.run_dir else None


def is_finished(job: Job) -> bool:
    row = read_row(job)
    return row is not None and row.get("status") in FINISHED


def base_row(job: Job) -> dict[str, Any]:
    return {
        "task": job.task,
        "method": job.method,
        "seed": job.seed,
        "budget": job.budget,
        "env_steps": 0,
        "success": "",
        "ci95_low": "",
        "ci95_high": "",
        "episodes": 0,
        "wall": 0.0,
        "status": "crashed",
        "run_dir": job.run_dir,
        "env": job.env,
        "edges": job.edges,
        "train_wall_s": 0.0,
        "eval_wall_s": 0.0,
        "path": "",
        "error": "",
        "trained_env_steps": "",
        "reused_edges": "",
    }


def store_counts(m: Any, store: Any) -> dict[str, Any]:
    """``trained_env_steps`` and ``reused_edges`` of a run with an edge store (empty without)."""
    if store is None or m.trained_env_steps is None:
        return {"trained_env_steps": "", "reused_edges": ""}
    reused = sum(1 for r in m.edges.values() if r.reused_env_steps)
    return {"trained_env_steps": m.trained_env_steps, "reused_edges": reused}


def run_job(job: Job) -> dict[str, Any]:
    """Train (or resume) and evaluate one job; returns its row (also saved to its row file)."""
    from dirl_cli.run import checkpoint as ck

    row = base_row(job)
    t0 = time.perf_counter()
    try:
        _train_and_eval(job, row)
    except KeyboardInterrupt:
        raise
    except Exception as e:  # a crashed job is a row, never a crashed sweep
        row["status"] = "crashed"
        row["error"] = f"{type(e).__name__}: {e}".splitlines()[0][:300]
        row["traceback"] = traceback.format_exc(limit=8)
    row["wall"] = round(time.perf_counter() - t0, 2)
    ck.write_json(Path(job.row_file), row)
    row.pop("traceback", None)
    return row


def _train_and_eval(job: Job, row: dict[str, Any]) -> None:
    from dirl_cli.core.errors import TrainingError
    from dirl_cli.lifecycle.evaluate import evaluate, load_run
    from dirl_cli.lifecycle.train import override, train
    from dirl_cli.run.run import Run
    from dirl_cli.task.config import load_task

    run_dir = Path(job.run_dir)
    store = None
    if job.store is not None:
        from dirl_cli.store import EdgeStore

        store = EdgeStore(job.store)
    cb = None
    if job.tensorboard is not None:
        from dirl_cli.run.callbacks import TensorBoardWriter

        cb = TensorBoardWriter(Path(job.tensorboard) / job.id)
    t0 = time.perf_counter()
    try:
        if Run(run_dir).has_record:
            m = Run.open(run_dir).record
            if not m.complete:
                m = train(
                    run_dir=run_dir, resume=True, workers=job.workers, store=store, callback=cb
                )
        else:
            task = override(
                load_task(job.task_file),
                seed=job.seed,
                episodes_per_edge=job.budget,
                method=job.method,
            )
            m = train(
                with_env_steps(task, job.env_steps),
                run_dir,
                workers=job.workers,
                store=store,
                callback=cb,
            )
    except TrainingError as e:
        if not Run(run_dir).has_record:  # the method refused the task
            row.update(status="refused", error=str(e).splitlines()[0][:300])
            return
        m = Run.open(run_dir).record
        row.update(status="no-path", env_steps=m.total_env_steps, error=str(e).split(":")[0])
        row.update(store_counts(m, store))
        row["train_wall_s"] = round(time.perf_counter() - t0, 2)
        return
    row["train_wall_s"] = round(time.perf_counter() - t0, 2)
    row["env_steps"] = m.total_env_steps
    row.update(store_counts(m, store))
    t1 = time.perf_counter()
    run = load_run(run_dir)
    try:
        res = evaluate(run, job.eval_episodes, seed=EVAL_SEED_BASE + job.seed)
    finally:
        run.close()
    lo, hi = res.ci95
    row.update(
        status="ok",
        success=res.rate,
        ci95_low=lo,
        ci95_high=hi,
        episodes=res.episodes,
        eval_wall_s=round(time.perf_counter() - t1, 2),
        path="-".join(map(str, m.path or [])),
    )
