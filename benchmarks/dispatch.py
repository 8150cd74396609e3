"""One small seam for running benchmark jobs: serially, on a local process pool, or (later)
on a cluster. A dispatcher maps a top-level function over picklable job descriptions and
yields results as they finish."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, Protocol


class Dispatcher(Protocol):
    def run(self, fn: Callable[[Any], Any], jobs: Iterable[Any]) -> Iterator[Any]: ...


class SerialDispatcher:
    def run(self, fn, jobs):
        for job in jobs:
            yield fn(job)


class ProcessPoolDispatcher:
    """Local processes, one per core by default; each job should pin its own threads."""

    def __init__(self, workers: int | None = None):
        self.workers = workers or os.cpu_count() or 1

    def run(self, fn, jobs):
        jobs = list(jobs)
        with ProcessPoolExecutor(max_workers=self.workers) as pool:
            futures = [pool.submit(fn, job) for job in jobs]
            for fut in as_completed(futures):
                yield fut.result()


def make_dispatcher(kind: str, workers: int | None = None) -> Dispatcher:
    if kind == "serial":
        return SerialDispatcher()
    if kind == "process":
        return ProcessPoolDispatcher(workers)
    raise ValueError(f"unknown dispatcher {kind!r} (serial, process)")
