"""Where sweep jobs run: Ray (local or a cluster), a local process pool, or this process.

A backend maps :func:`~dirl_cli.sweep.jobs.run_job` over jobs and yields ``(job, row)`` as
each finishes, in finishing order. A job that dies without returning (a killed worker, a
lost node) comes back as a ``crashed`` row that is not saved, so the next sweep resumes it.

* ``ray``: ``ray.init()`` starts a local Ray with ``jobs`` CPUs, or joins the cluster at
  ``address`` (``ray start --head`` on one machine, ``ray start --address ...`` on the
  others; every node needs dirl installed and the sweep's ``--out`` on a shared file
  system). One CPU per job (``workers`` CPUs when jobs train siblings in parallel).
* ``process``: ``jobs`` spawned local processes (the default when Ray is not installed).
* ``serial``: one job after another in this process (debugging, tests).

Each job pins BLAS/OpenMP to one thread, so ``jobs`` processes share the cores evenly.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from typing import Any, Protocol

from dirl_cli.core.errors import DirlError, UsageError
from dirl_cli.sweep.jobs import Job, run_job

BACKENDS = ("ray", "process", "serial")
THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def lost_row(job: Job, err: BaseException) -> dict[str, Any]:
    """The row of a job whose process never returned."""
    from dirl_cli.sweep.jobs import base_row

    row = base_row(job)
    row["error"] = f"{type(err).__name__}: {err}".splitlines()[0][:300]
    return row


class Backend(Protocol):
    name: str
    slots: int  # jobs that can run at once

    def run(self, jobs: list[Job]) -> Iterator[tuple[Job, dict[str, Any]]]: ...

    def close(self) -> None: ...


class SerialBackend:
    name = "serial"
    slots = 1

    def run(self, jobs):
        for job in jobs:
            yield job, run_job(job)

    def close(self) -> None: ...


class ProcessBackend:
    name = "process"

    def __init__(self, jobs: int):
        self.slots = jobs

    def run(self, jobs):
        if not jobs:
            return
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        saved = {k: os.environ.get(k) for k in THREAD_ENV}
        os.environ.update(THREAD_ENV)  # inherited by the spawned workers only
        try:
            pool = ProcessPoolExecutor(max_workers=self.slots, mp_context=mp.get_context("spawn"))
            futures = {pool.submit(run_job, j): j for j in jobs}
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        try:
            for fut in as_completed(futures):
                job = futures[fut]
                try:
                    yield job, fut.result()
                except Exception as e:  # the worker died (BrokenProcessPool, ...)
                    yield job, lost_row(job, e)
        except BaseException:  # Ctrl-C: no queued job may start; a stopped run resumes later
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.terminate()
            raise
        finally:
            pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None: ...


class RayBackend:
    """Ray starts (or joins its cluster) only when there is a job to run."""

    name = "ray"

    def __init__(self, jobs: int | None, address: str | None, cpus_per_job: int = 1):
        self.jobs, self.address, self.cpus = jobs, address, cpus_per_job
        self.ray: Any = None
        self.started = False
        self.where = "local" if address is None else address

    @property
    def slots(self) -> int:
        if self.ray is None:
            return max(1, (self.jobs or 1) // self.cpus) if self.address is None else 1
        return max(1, int(self.ray.cluster_resources().get("CPU", 1)) // self.cpus)

    def _start(self) -> Any:
        import ray

        if not ray.is_initialized():
            ray.init(
                address=self.address,
                num_cpus=self.jobs if self.address is None else None,
                include_dashboard=False,
                log_to_driver=False,
                logging_level="error",
                runtime_env={"env_vars": dict(THREAD_ENV)},
            )
            self.started = True
        self.ray = ray
        return ray

    def run(self, jobs):
        if not jobs:
            return
        ray = self._start()
        remote = ray.remote(num_cpus=self.cpus, max_retries=0)(run_job)
        refs = {remote.remote(j): j for j in jobs}
        try:
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    job = refs.pop(ref)
                    try:
                        yield job, ray.get(ref)
                    except Exception as e:  # RayTaskError, a lost worker or node
                        yield job, lost_row(job, e)
        finally:
            for ref in refs:
                ray.cancel(ref)

    def close(self) -> None:
        if self.started:
            self.ray.shutdown()
            self.started = False


def ray_available() -> bool:
    from dirl_cli.core.extras import missing

    return not missing("ray")


def make_backend(
    name: str | None, jobs: int | None = None, address: str | None = None, workers: int = 1
) -> Backend:
    """The backend ``name`` (None: ray if importable, else process)."""
    if name is None:
        name = "ray" if ray_available() else "process"
    if name not in BACKENDS:
        from dirl_cli.core.errors import did_you_mean

        raise UsageError(f"unknown backend `{name}` (--backend){did_you_mean(name, BACKENDS)}")
    from dirl_cli.core.limits import MAX_PROCESSES

    if jobs is not None and not 1 <= jobs <= MAX_PROCESSES:
        raise UsageError(f"--jobs must be from 1 to {MAX_PROCESSES}")
    if not 1 <= workers <= MAX_PROCESSES:
        raise UsageError(f"--workers must be from 1 to {MAX_PROCESSES}")
    if address is not None and name != "ray":
        raise UsageError(f"--address joins a Ray cluster; it needs --backend ray, not {name}")
    if name == "ray":
        if not ray_available():
            raise DirlError(
                '--backend ray: ray is not installed (pip install "dirl[ray]"), '
                "or use --backend process"
            )
        return RayBackend(jobs or os.cpu_count() or 1, address, workers)
    if name == "process":
        return ProcessBackend(jobs or os.cpu_count() or 1)
    return SerialBackend()
