"""Worker processes that train sibling edges for DiRL (``dirl train --workers N``).

Each worker binds the run's own saved task (``task.yaml``/``env.yaml`` in the run
directory, what ``--resume`` reads) once, when it starts, and then trains the edges it is
given with :func:`dirl_cli.methods.edges.train_edge`: the same function, on the same task,
edge and start states, that the main process runs, so a result does not depend on which
process trained it. Workers are forked when this process runs a single thread (a fork
costs nothing; a spawned worker re-imports numpy and dirl, about a second on a busy
machine, which a short rooms run notices) and spawned otherwise (under Ray, or while a
progress display thread runs), where forking is unsafe. They start on first use.

A world that cannot restore a state (replay mode) needs the policies of the path to the
edge's source: they are on disk before the source is popped, and the worker loads them.
A worker asks the run's edge store (if any) first and writes what it trains into it,
under the edge key's lock, like the main process (:func:`~dirl_cli.methods.edges.train_once`).
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dirl_cli.graph import Edge

if TYPE_CHECKING:
    from concurrent.futures import Future

_STATE: dict[str, Any] = {}  # per worker process: the bound task and its run directory


def _init(run_dir: str, store: Any = None) -> None:
    import signal

    from dirl_cli.run.run import Run
    from dirl_cli.task.bind import bind_task

    # Ctrl-C is the main process's to handle (it saves the run and closes the pool); a
    # forked worker must not inherit `dirl train`'s SIGTERM -> KeyboardInterrupt either
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)

    _STATE["run_dir"] = Path(run_dir)
    _STATE["store"] = store
    # the run's own files, which the main process checked (and chose to trust) before
    run = Run.open(run_dir)
    _STATE["bound"] = bind_task(run.task(trust_code=True), recorded=run.record.graph)


def _train(edge: Edge, path: list[Edge], start: np.ndarray, batch: int | None, key: Any) -> Any:
    from dirl_cli.methods.edges import train_edge, train_once

    b = _STATE["bound"]
    prefix = None
    if path and not b.sim.can_restore:
        from dirl_cli.methods.edges import load_edge_policy
        from dirl_cli.planning.replay import ReplayPrefix
        from dirl_cli.run.run import Run

        run_dir = _STATE["run_dir"]
        m = Run.open(run_dir).record
        policies = [load_edge_policy(run_dir, m.edges[e.key], algo=b.task.train.algo) for e in path]
        targets = [b.pred_fn(b.graph.target(e)) for e in path]
        limits = [m.edges[e.key].step_limit(b.task.train.steps_per_edge) for e in path]
        prefix = ReplayPrefix(b.sim, policies, targets, limits)
    store = _STATE.get("store")
    return train_once(
        store, key, b, edge, lambda: train_edge(b, edge, start, prefix, batch, key=key)
    )


class EdgePool:
    """``n`` worker processes for one run directory; :meth:`submit` returns a Future of a
    :class:`~dirl_cli.methods.edges.TrainedEdge`."""

    def __init__(self, run_dir: Path, n: int, store: Any = None):
        # imported here: a run without workers (the default) does not load them
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        single = threading.active_count() == 1
        method = "fork" if single and "fork" in mp.get_all_start_methods() else "spawn"
        self.executor = ProcessPoolExecutor(
            max_workers=n,
            mp_context=mp.get_context(method),
            initializer=_init,
            initargs=(str(run_dir), store),
        )

    def submit(
        self, edge: Edge, path: list[Edge], start: np.ndarray, batch: int | None, key: Any
    ) -> Future:
        return self.executor.submit(_train, edge, list(path), start, batch, key)

    def close(self, abort: bool = False) -> None:
        """Shut the workers down; ``abort`` (an interrupt or a crash) stops running edges too."""
        if abort:
            for proc in list(getattr(self.executor, "_processes", {}).values()):
                proc.terminate()
        self.executor.shutdown(wait=True, cancel_futures=True)
