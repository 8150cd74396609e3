"""``dirl train``'s live progress: a rich bar per edge on a terminal, plain lines otherwise,
nothing with ``--quiet``; one line per popped vertex, trained edge and judged result."""

from __future__ import annotations

import math
import time
from typing import Any

from dirl_cli.cli.common import console
from dirl_cli.core.errors import sanitize
from dirl_cli.run.callbacks import TrainCallback


def _one_line(text: str) -> str:
    """Text from a record (a stop reason) as one terminal-safe line."""
    return sanitize(str(text)).replace("\n", " ").replace("\r", " ")[:300]


class TrainProgress(TrainCallback):
    """The callback ``dirl train`` hands to :func:`dirl_cli.lifecycle.train.train`: rich display on a
    terminal; plain lines otherwise; nothing with --quiet."""

    def __init__(self, quiet: bool):
        self.graph_note = ""  # what the run's method says about the graph (its registry entry)
        self.curve_rows = 0
        self.judging = False  # the final policy's judged rollouts have begun
        self.quiet = quiet
        self.tty = console.is_terminal
        self.bar = None
        self.task_id = None
        self.graph = None
        self.last_line = 0.0
        self.t0 = time.perf_counter()
        self.trained = 0  # edges trained (or loaded from the run or the edge store) so far
        self.from_store = 0  # of those, edges read from the edge store
        self.steps = 0  # env steps of those edges
        self.seen: dict[str, int] = {}  # edge key -> env steps counted (a retry adds the rest)
        self.keys: dict[str, tuple[str, int]] = {}  # edge key -> (store key, tries) counted

    def on_start(self, run_dir, graph, resumed):
        self.graph = graph
        self.t0 = time.perf_counter()
        self.say(f"run directory: {run_dir}")
        self.say(
            f"graph: {len(graph.vertices)} vertices, {len(graph.edges)} edges"
            + (f" ({self.graph_note})" if self.graph_note else "")
            + (f"; resuming with {resumed} edges already trained" if resumed else "")
        )
        from dirl_cli.graph.legs import describe

        for line in describe(graph):  # DiRL's long edges, split into legs
            self.say(line)

    def on_checkpoint(self, manifest):
        if manifest.status == "complete" and not self.judging:
            self.judging = True  # the final rollouts, judged by the spec's monitor
            self.stop_bar()
            self.say(
                f"judging the final policy on {manifest.config.get('eval', {}).get('episodes', '')} "
                "fresh rollouts (eval.episodes) by the spec's monitor ..."
            )

    def on_curve(self, row):
        if "iteration" not in row and self.judging:
            lo, hi = row["ci95"]
            wins = round(row["success"] * row["episodes"])
            self.say(
                f"judged: success {row['success']:.3f} [95% CI {lo:.3f}, {hi:.3f}] "
                f"({wins}/{row['episodes']} rollouts"
                + (f", horizon {row['horizon']}" if "horizon" in row else "")
                + f"); {time.perf_counter() - self.t0:.1f} s elapsed"
            )
        self.curve_rows += 1
        if "iteration" in row and self.curve_rows % 10 == 0:  # SPECTRL, TLTL
            self.say(
                f"iteration {row['iteration']}: success {row['success']:.3f} on "
                f"{row['episodes']} fresh rollouts; {row['env_steps']:,} env steps"
            )

    def on_vertex(self, u, cost, queue):
        prob = math.exp(-cost) if math.isfinite(cost) else 0.0
        self.say(
            f"vertex u{u} popped: path estimate {prob:.3f}; queue: "
            + (", ".join(f"u{q}" for q in queue) or "empty")
        )

    def on_edge_start(self, edge, budget, cached):
        if cached:
            return
        self.start_bar(edge, budget)

    def on_iteration(self, edge, info):
        self.update_bar(edge, info)

    def on_edge_end(self, edge, rec):
        from dirl_cli.algos.base import StopRule

        self.stop_bar()
        self.trained += edge.key not in self.seen
        self.from_store += edge.key not in self.seen and bool(rec.reused_env_steps)
        before = self.seen.get(edge.key, 0)  # a retry's record counts the attempts before
        seen = self.keys.get(edge.key)
        if (
            rec.store_key
            and seen
            and seen[0] != rec.store_key
            and (seen[1] == len(rec.retries) or not rec.retries)
        ):  # trained again from other start states (a superseded record): all new, whatever
            before = 0  # tries the record it replaces had
        self.keys[edge.key] = (rec.store_key, len(rec.retries))
        grown = int(rec.env_steps) >= before
        self.steps += int(rec.env_steps) - before if grown else int(rec.env_steps)
        self.seen[edge.key] = int(rec.env_steps)
        lo, hi = rec.ci95
        cost = (
            f"reused from the edge store (record {rec.store_key[:12]}): "
            f"{rec.reused_env_steps:,} env steps saved"
            if rec.reused_env_steps and not rec.retries
            else f"{rec.env_steps:,} env steps, {rec.wall_s:.1f} s"
        )
        self.say(
            f"edge u{edge.src} -> u{edge.dst} [{rec.target}]: p = {rec.estimate:.3f} "
            f"[{lo:.3f}, {hi:.3f}] ({rec.successes}/{rec.episodes}), "
            f"{cost}; " + self.overall()
        )
        for r in rec.retries:
            n, why = r["attempt"] + 1, _one_line(r["stop"])
            if "successes" in r:  # a weak path edge's tries: the best is kept
                self.say(f"  attempt {n}: {why}; {r['successes']}/{rec.episodes}, not kept")
            else:
                self.say(f"  attempt {n}: {why}; retried with a fresh seed")
        if rec.stop and (rec.retries or StopRule.of_record(rec) is not StopRule.PASSED_CHECK):
            whose = " (the record's)" if rec.reused_env_steps and not rec.retries else ""
            self.say(f"  learner{whose}: {_one_line(rec.stop)}")

    def on_finish(self, manifest):
        self.stop_bar()

    def overall(self, steps: int = 0) -> str:
        """Progress of the whole run: edges trained of those in the graph, steps, elapsed."""
        known = len(self.graph.edges) if self.graph is not None else 0
        reused = f" ({self.from_store} from the edge store)" if self.from_store else ""
        return (
            f"run: {self.trained}/{known} edges trained{reused}, {self.steps + steps:,} env "
            f"steps, {time.perf_counter() - self.t0:.1f} s elapsed"
        )

    def say(self, text: str) -> None:
        if self.quiet:
            return
        text = sanitize(text)  # a stop reason or target read from a record or a store
        if self.bar is not None:
            self.bar.console.print(text, markup=False, highlight=False)
        else:
            console.print(text, markup=False, highlight=False)

    def start_bar(self, edge, budget) -> None:
        if edge.key in self.seen:  # a DiRL retry (the edge's end says why) or an R-avi round
            self.say(f"training edge u{edge.src} -> u{edge.dst} again (budget {budget:,} episodes)")
        if self.quiet or not self.tty:
            if edge.key not in self.seen:
                self.say(f"training edge u{edge.src} -> u{edge.dst} (budget {budget:,} episodes)")
            return
        from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

        self.bar = Progress(
            TextColumn("[bold]edge {task.fields[edge]}"),
            BarColumn(),
            TextColumn("{task.fields[info]}"),
            TimeElapsedColumn(),
            console=console,
            transient=True,
        )
        self.bar.start()
        self.task_id = self.bar.add_task(
            "edge", total=1.0, edge=f"u{edge.src}->u{edge.dst}", info=""
        )

    def update_bar(self, edge, info: dict[str, Any]) -> None:
        total = info.get("iterations") or info.get("episodes_total")
        done = info.get("iteration") or info.get("episodes")
        succ = info.get("success_rate")
        text = f"{info.get('env_steps', 0):,} steps" + (
            f", rollout success {succ:.2f}" if succ is not None else ""
        )
        if self.bar is not None and total:
            known = len(self.graph.edges) if self.graph is not None else 0
            text += (
                f" | run: {self.trained}/{known} edges, "
                f"{self.steps + info.get('env_steps', 0):,} steps"
            )
            self.bar.update(self.task_id, completed=min(1.0, done / total), info=text)
        elif not self.quiet and not self.tty and time.monotonic() - self.last_line > 10:
            self.last_line = time.monotonic()
            self.say(f"  ... {done}/{total} iterations, {text}")

    def stop_bar(self) -> None:
        if self.bar is not None:
            self.bar.stop()
            self.bar = None
