"""``dirl eval RUN``: success probability of the learned path policy, judged by the spec."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import TrustCode, console, err_console, need_extra
from dirl_cli.core.errors import DirlError, UsageError
from dirl_cli.core.limits import MAX_ROLLOUTS, MAX_STEPS


def _json_error(run_dir: Path, e: DirlError) -> None:
    from dirl_cli.lifecycle.evaluate import IncompleteRunError

    status = e.state if isinstance(e, IncompleteRunError) else "error"
    print(json.dumps({"run": str(run_dir), "status": status, "error": str(e)}, indent=2))
    err_console.print(f"error: {e}")
    raise typer.Exit(1)


def _training_bound(run) -> dict | None:
    """A path of trained edges (DiRL): its training estimate and 95% bound; else None."""
    from dirl_cli.core.stats import bound_words, path_bound

    counts = [(run.record.edges[k].successes, run.record.edges[k].episodes) for k in run.path_edges]
    if not counts:
        return None
    est, low = path_bound(counts)
    return {"estimate": est, "bound95": low, "words": bound_words(counts)}


def _print_summary(name: str, data: dict) -> None:
    """The human-readable report of `dirl eval`."""
    lo, hi = data["ci95"]
    from rich.markup import escape

    from dirl_cli.core.errors import one_line

    console.print(
        f"[bold]{escape(one_line(name, 200))}[/]: success {data['success_rate']:.3f} "
        f"[95% CI {lo:.3f}, {hi:.3f}] ({data['successes']}/{data['episodes']} rollouts, "
        f"horizon {data['horizon']}, judged by the spec's monitor)",
        markup=True,
    )
    if not data["per_edge"]:  # a method without a path policy (SPECTRL, TLTL)
        console.print(f"training used {data['train_env_steps']:,} env steps")
        return
    from rich.table import Table

    if not data["per_edge"]:  # a method without a path (QRM, CRM, HRM)
        console.print(f"training used {data['train_env_steps']:,} env steps")
        return
    t = Table(title="path edges")
    for col in ("edge", "target", "completed / started", "rate [95% CI]", "training estimate"):
        t.add_column(col)
    for pe in data["per_edge"]:
        rate = (
            "n/a"
            if pe["rate"] is None
            else f"{pe['rate']:.3f} [{pe['ci95'][0]:.3f}, {pe['ci95'][1]:.3f}]"
        )
        t.add_row(
            one_line(pe["edge"], 200),
            one_line(pe["target"], 200),
            f"{pe['completed']}/{pe['started']}",
            rate,
            f"{pe['train_estimate']:.3f}",
        )
    console.print(t)
    if "training" in data:
        console.print(f"training: {data['training']['words']}")
    console.print(f"training used {data['train_env_steps']:,} env steps")


def _check_options(seed: int, horizon: int | None, plot: Path | None, video: Path | None) -> None:
    """`dirl eval`'s options that typer does not bound, refused before the run is read
    (--plot and --video: their file names and the plot extra)."""
    if seed < 0:
        raise UsageError("--seed must be a non-negative integer")
    if horizon is not None and horizon < 1:
        raise UsageError("--horizon must be at least 1")
    if plot is not None and plot.suffix.lower() not in (".png", ".svg", ".pdf"):
        raise UsageError(f"{plot}: --plot needs a .png, .svg or .pdf file name")
    if plot is not None:
        need_extra("matplotlib", "plot", "--plot")
    if video is not None and video.suffix.lower() != ".gif":
        raise UsageError(f"{video}: --video needs a .gif file name")
    if video is not None:
        need_extra("matplotlib", "plot", "--video")


def _judge(
    run, n: int, seed: int, horizon: int | None, fresh: bool, plot: Path | None, video: Path | None
) -> dict:
    """The summary of ``n`` rollouts of ``run`` (those judged at training when they are the
    same and neither ``fresh``, ``plot`` nor ``video`` asks for new ones), drawn to ``plot``
    and animated to ``video``."""
    from dirl_cli.lifecycle.evaluate import default_horizon, evaluate, summary

    if plot is not None:
        from dirl_cli.plots import check_plottable

        check_plottable(run)  # before any rollout
    if video is not None:
        from dirl_cli.plots.video import check_animatable

        check_animatable(run)  # before any rollout
    keep = plot is not None or video is not None
    res = None
    if not fresh and not keep:
        from dirl_cli.lifecycle.judged_at_training import reused

        res = reused(run, n, seed, horizon or default_horizon(run))
    if res is None:
        if err_console.is_terminal:  # progress for a person (logs keep the result)
            h = horizon or default_horizon(run)
            err_console.print(
                f"rolling out {n:,} episodes of horizon {h:,} (judged by the spec's monitor) ...",
                markup=False,
                highlight=False,
            )
        res = evaluate(run, n, seed, horizon, keep=keep)
    data = summary(run, res)
    data["reused_from_training"] = bool(res.extra.get("reused"))
    training = _training_bound(run)
    if training is not None:
        data["training"] = training
    if plot is not None:
        from dirl_cli.plots import plot_run

        plot_run(run, res, plot)
        data["plot"] = str(plot)
    if video is not None:
        from dirl_cli.plots.video import write_video

        write_video(run, res, video)
        data["video"] = str(video)
    return data


def register(app: typer.Typer) -> None:
    @app.command("eval")
    def eval_cmd(
        run_dir: Annotated[Path, typer.Argument(help="A run directory written by `dirl train`.")],
        episodes: Annotated[
            int | None,
            typer.Option(
                "--episodes",
                max=MAX_ROLLOUTS,
                help="Rollouts (default: the task's eval.episodes).",
            ),
        ] = None,
        seed: Annotated[int, typer.Option("--seed", help="Seed of the evaluation rollouts.")] = 0,
        horizon: Annotated[
            int | None,
            typer.Option(
                "--horizon", max=MAX_STEPS, help="Steps per rollout (default: the task's)."
            ),
        ] = None,
        as_json: Annotated[bool, typer.Option("--json", help="Print JSON.")] = False,
        plot: Annotated[
            Path | None, typer.Option("--plot", help="Draw sample trajectories to a PNG.")
        ] = None,
        video: Annotated[
            Path | None,
            typer.Option(
                "--video",
                help="Animate sample rollouts to a GIF: the --plot picture, step by step.",
            ),
        ] = None,
        fresh: Annotated[
            bool,
            typer.Option(
                "--fresh",
                help="Roll out again even when training already judged these rollouts.",
            ),
        ] = False,
        trust_code: TrustCode = False,
    ) -> None:
        """Estimate how often the learned policy satisfies the specification."""
        from dirl_cli.lifecycle.evaluate import load_run

        _check_options(seed, horizon, plot, video)
        try:
            run = load_run(run_dir, trust_code=trust_code)
        except DirlError as e:
            if as_json and not isinstance(e, UsageError):  # a failed or incomplete run: JSON too
                _json_error(run_dir, e)
            raise
        try:
            n = episodes if episodes is not None else run.bound.task.eval.episodes
            data = _judge(run, n, seed, horizon, fresh, plot, video)
        except DirlError as e:
            if as_json and not isinstance(e, UsageError):
                _json_error(run_dir, e)
            raise
        finally:
            run.close()
        if as_json:
            print(json.dumps(data, indent=2))
            return
        _print_summary(run.record.name, data)
        if data["reused_from_training"]:
            console.print(
                "(these are the rollouts judged at the end of training: same policy, episodes, "
                "horizon and seed; --fresh rolls them out again)"
            )
        if plot is not None:
            console.print(f"wrote {plot}")
        if video is not None:
            console.print(f"wrote {video}")
