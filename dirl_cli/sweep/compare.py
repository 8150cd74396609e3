"""``dirl compare``'s table and plots: every method's learning curve on the same axes.

``OUT/curves.csv`` has one row per curve point of every run (:data:`CURVE_FIELDS`):
``kind`` is ``curve`` for a row of the run's ``curve.jsonl`` (SPECTRL, TLTL: the current
policy every ``eval_every`` iterations on fresh rollouts of H steps; DiRL: its path policy
when the search ends) and ``final`` for the sweep's evaluation of the returned policy
(the task's ``eval.episodes`` fresh rollouts at its eval horizon, the same for every
method). Success is always judged by the spec's Boolean monitor.

``compare-<env>.png`` (Figure 3's layout): one panel per task, success against env steps,
one colour per method (its registry entry's ``colour``), one legend for all panels. A method
with an env-step budget (every baseline) is a line, the mean over its runs of their ``curve``
rows, each run's curve starting at (0, 0) and read (and drawn) as a step function, cut at the
shortest run's last point, with a +-1 std band. A method budgeted in episodes per edge (DiRL,
several budgets k) is points: the mean env steps and mean ``final`` success over seeds at each
k, error bars +-1 std. R-avi's curve is the spec's success like every method's; its
``reach_final`` (the paper's upper bound) stays in ``curve.jsonl`` and is not drawn.

Rerunning ``dirl compare`` into the same directory merges (:func:`merge_rows`): the rows
of the runs it redoes are rebuilt from their run directories, every other row stays, so a
comparison can grow by methods without losing earlier ones (whose run directories may be
gone).
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.run.run import Run

CURVES = "curves.csv"
CURVE_FIELDS = [
    "task",
    "method",
    "seed",
    "budget",
    "kind",
    "env_steps",
    "success",
    "ci95_low",
    "ci95_high",
    "episodes",
    "wall_s",
    "env",
    "run_dir",
]
STORE_FIELDS = ["trained_env_steps", "reused_edges"]
"""Written after :data:`CURVE_FIELDS` (and :data:`dirl_cli.sweep.results.FIELDS`): a run
with an edge store, the env steps it trained itself and the edges it reused from the store
(``env_steps`` counts those at their cost); empty for a method without a store. Optional
when read (tables written before them)."""


def curve_rows(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The tidy curve table of a sweep's result rows (pending and crashed jobs left out)."""
    out: list[dict[str, Any]] = []
    for r in results:
        if r.get("status") not in ("ok", "no-path"):
            continue
        base = {k: r[k] for k in ("task", "method", "seed", "budget", "env", "run_dir")}
        store = {k: r.get(k, "") for k in STORE_FIELDS}
        path = Run(r["run_dir"]).curve_file
        lines = path.read_text(encoding="utf-8").splitlines() if path.is_file() else []
        for line in lines:
            p = json.loads(line)
            if p.get("success") is None:  # a row without a measured success
                continue
            lo, hi = p.get("ci95") or ("", "")
            if "reused_edges" in p:  # the point's own counts
                own = {k: p[k] for k in STORE_FIELDS}
            elif store["reused_edges"] in (0, "0"):  # a store run that reused nothing
                own = {"trained_env_steps": p["env_steps"], "reused_edges": 0}
            else:
                own = {k: "" for k in STORE_FIELDS}
            out.append(
                base
                | own
                | {
                    "kind": "curve",
                    "env_steps": p["env_steps"],
                    "success": p["success"],
                    "ci95_low": lo,
                    "ci95_high": hi,
                    "episodes": p["episodes"],
                    "wall_s": p["wall_s"],
                }
            )
        ok = r["status"] == "ok"
        out.append(
            base
            | store
            | {
                "kind": "final",
                "env_steps": r["env_steps"],
                "success": r["success"] if ok else 0.0,
                "ci95_low": r["ci95_low"] if ok else "",
                "ci95_high": r["ci95_high"] if ok else "",
                "episodes": r["episodes"],
                "wall_s": r["train_wall_s"],
            }
        )
    return out


def merge_rows(old: list[dict[str, Any]], new: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """``old`` rows (an earlier table of the same directory) that ``new`` does not redo,
    then ``new``: an old row goes when ``new`` has a row of the same run and kind (a run
    whose directory is gone keeps its old curve rows)."""
    redone = {(r["run_dir"], r.get("kind", "")) for r in new}
    return [r for r in old if (r["run_dir"], r.get("kind", "")) not in redone] + new


class Budget:
    """``dirl compare --budget``: env steps per run of every method that takes a budget,
    per task. Comma-separated entries, each ``VALUE`` (every task without its own entry) or
    ``TASK=VALUE`` (TASK a task label such as ``rooms9/phi1``, or its file stem ``phi1``
    for every task of that name); VALUE is a number of env steps (``5000000``, ``5e6``) or
    ``auto:F``, F times DiRL's mean env steps at its largest k for that task (mean over
    seeds, the runs in the same comparison directory, so DiRL runs first)."""

    def __init__(self, text: str):
        from dirl_cli.core.errors import UsageError

        self.text = text
        self.default: tuple[str, float] | None = None
        self.per_task: dict[str, tuple[str, float]] = {}
        for part in (p.strip() for p in text.split(",")):
            task, eq, value = part.rpartition("=")
            if not part or (eq and not task.strip()):
                raise UsageError(f"--budget: `{part}` is not VALUE or TASK=VALUE")
            v = self._value(value.strip(), part)
            key = task.strip()
            if not eq:
                if self.default is not None:
                    raise UsageError("--budget gives more than one value for all tasks")
                self.default = v
            elif self.per_task.setdefault(key, v) != v:
                raise UsageError(f"--budget gives task `{key}` two values")

    @staticmethod
    def _value(text: str, part: str) -> tuple[str, float]:
        from dirl_cli.core.errors import UsageError

        kind, colon, num = text.partition(":")
        try:
            x = float(num if colon else text)
        except ValueError:
            x = float("nan")
        if colon and kind != "auto":
            raise UsageError(f"--budget: `{part}`: write auto:F (F times DiRL's env steps)")
        if not (x > 0 and x < 1e13):  # also catches nan
            raise UsageError(f"--budget: `{part}` is not a positive number below 1e13")
        if not colon and (x != int(x) or x < 1):
            raise UsageError(f"--budget: `{part}` is not a whole number of env steps")
        return ("auto", x) if colon else ("steps", x)

    @property
    def needs_dirl(self) -> bool:
        vals = [*self.per_task.values(), *([self.default] if self.default else [])]
        return any(k == "auto" for k, _ in vals)

    def entry(self, label: str) -> tuple[str, float] | None:
        stem = label.rpartition("/")[2]
        return self.per_task.get(label, self.per_task.get(stem, self.default))

    def check_tasks(self, labels: list[str]) -> None:
        """Every ``TASK=`` entry names one of the tasks (a typo is an error, not a no-op)."""
        from dirl_cli.core.errors import UsageError

        names = set(labels) | {x.rpartition("/")[2] for x in labels}
        for key in self.per_task:
            if key not in names:
                import difflib

                near = difflib.get_close_matches(key, sorted(names), n=1)
                hint = f"; did you mean `{near[0]}`?" if near else ""
                raise UsageError(f"--budget: `{key}` is none of the tasks compared{hint}")

    def resolve(
        self, labels: list[str], rows: list[dict[str, Any]], auto: bool = True
    ) -> dict[str, int]:
        """Env steps per task label (tasks with no entry left out); ``rows``: the curve
        table that holds DiRL's runs, for ``auto:F`` (``auto`` False: those tasks left out
        too)."""
        from dirl_cli.core.errors import UsageError

        out: dict[str, int] = {}
        for label in labels:
            e = self.entry(label)
            if e is None:
                continue
            kind, x = e
            if kind == "steps":
                out[label] = int(x)
                continue
            if not auto:
                continue
            mean = dirl_mean_steps(rows, label)
            if mean is None:
                raise UsageError(
                    f"--budget auto:{x:g} for {label}: the comparison directory has no DiRL "
                    "run of that task (add dirl to --methods, or give a number)"
                )
            out[label] = max(1, int(np.ceil(x * mean[1])))
        return out


def dirl_mean_steps(rows: list[dict[str, Any]], task: str) -> tuple[int, float] | None:
    """(k, mean env steps over seeds) of DiRL's final rows at its largest k for ``task``."""
    from dirl_cli.core.registry import BUDGET_REFERENCE

    fin = [
        r
        for r in rows
        if r["method"] == BUDGET_REFERENCE and r["task"] == task and r["kind"] == "final"
    ]
    if not fin:
        return None
    k = max(int(_num(r["budget"])) for r in fin)
    steps = [_num(r["env_steps"]) for r in fin if int(_num(r["budget"])) == k]
    return k, float(np.mean(steps))


def write_curves(path: Path, rows: list[dict[str, Any]]) -> None:
    from dirl_cli.sweep.results import write_csv

    write_csv(path, rows, CURVE_FIELDS + STORE_FIELDS)


MAX_CURVES_BYTES = 64 * 1024 * 1024
"""Largest curves.csv read (a 7-method, 5-seed, 100-task comparison is under 5 MB)."""
_INT_COLUMNS = {"seed": 2**63 - 1, "budget": 10**13}
_FLOAT_COLUMNS = {"env_steps": 1e15, "success": 1.0}
_OPTIONAL_COLUMNS = {
    "ci95_low": 1.0,
    "ci95_high": 1.0,
    "episodes": 1e12,
    "wall_s": 1e12,
    "trained_env_steps": 1e15,
    "reused_edges": 1e6,
}
_TEXT_COLUMNS = ("task", "method", "env", "run_dir")


def read_curves(path: Path) -> list[dict[str, str]]:
    """The rows of a curves.csv, each checked (a foreign folder's table is input like any
    other): a bad row is an error naming the file, the line and the column."""
    import math

    from dirl_cli.core.errors import DirlError

    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_CURVES_BYTES + 1)
    except OSError as e:
        raise DirlError(f"{path}: cannot read the curve table ({e.strerror})") from None
    if len(raw) > MAX_CURVES_BYTES:
        raise DirlError(f"{path}: the curve table is larger than 64 MiB; not reading it")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise DirlError(f"{path}: the curve table is not UTF-8 text") from None
    reader = csv.DictReader(text.splitlines())
    rows = []
    try:
        for row in reader:
            where = f"{path}:{reader.line_num}"
            if None in row or None in row.values():
                raise DirlError(f"{where}: the row has another number of cells than the header")
            rows.append(row)
            for col in _TEXT_COLUMNS:
                if col in row and (not row[col] or len(row[col]) > 1000):
                    raise DirlError(
                        f"{where}: `{col}` must be a non-empty text of at most 1000 characters"
                    )
            if "kind" in row and row["kind"] not in ("curve", "final"):
                raise DirlError(
                    f"{where}: `kind` must be `curve` or `final`, got {row['kind'][:40]!r}"
                )
            for col, top in (
                *_INT_COLUMNS.items(),
                *_FLOAT_COLUMNS.items(),
                *_OPTIONAL_COLUMNS.items(),
            ):
                if col not in row or (row[col] == "" and col in _OPTIONAL_COLUMNS):
                    continue
                try:
                    x = float(row[col])
                except ValueError:
                    x = math.nan
                ok = math.isfinite(x) and 0 <= x <= top and (col not in _INT_COLUMNS or x == int(x))
                if not ok:
                    what = "a whole number" if col in _INT_COLUMNS else "a finite number"
                    raise DirlError(
                        f"{where}: `{col}` must be {what} in [0, {top:g}], got "
                        f"{row[col][:40]!r}; fix or delete the row"
                    )
    except csv.Error as e:
        raise DirlError(f"{path}:{reader.line_num}: not a CSV table ({e})") from None
    if reader.fieldnames is not None and not set(CURVE_FIELDS) <= set(reader.fieldnames):
        missing = sorted(set(CURVE_FIELDS) - set(reader.fieldnames))
        raise DirlError(f"{path}: not a `dirl compare` curve table (no column {missing[0]!r})")
    return rows


def mean_curve(
    runs: list[list[tuple[float, float]]], at: Any = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, mean, std) over runs, each a list of (env_steps, success) read as a step function
    from (0, 0): each run's value at x is its last point at or before x (a run holds its
    last value after its last point). Without ``at``, x is the union of the runs' x up to
    the shortest run's last x (the figure's curve, cut where a run ends); with ``at`` (a
    number or a sequence of them), x is ``at``, every run read there in full."""
    runs = [sorted([(0.0, 0.0), *r]) for r in runs if r]
    if at is not None:
        xs = np.atleast_1d(np.asarray(at, dtype=float))
    else:
        end = min(r[-1][0] for r in runs)
        xs = np.unique(np.concatenate([[x for x, _ in r if x <= end] for r in runs]))
    ys = []
    for r in runs:
        rx = np.array([x for x, _ in r])
        ry = np.array([y for _, y in r])
        ys.append(ry[np.maximum(np.searchsorted(rx, xs, side="right") - 1, 0)])
    y = np.array(ys)
    return xs, y.mean(axis=0), y.std(axis=0)


def _num(v: Any) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return 0.0


def drawn_as_points(method: str) -> bool:
    """Whether ``method`` is drawn as points, one per budget k (its registry entry: its
    runs end when its search does); an unknown method (a row of an older table) is a line."""
    from dirl_cli.core.registry import METHODS

    return method in METHODS and METHODS[method].drawn_as_points


def method_colours(methods: list[str]) -> dict[str, str]:
    """Each method's colour: its own (its registry entry's ``colour``, the same in every
    plot), the rest the next colours no entry has, in order."""
    from dirl_cli.core.registry import METHODS

    own = {m: e.colour for m, e in METHODS.items() if e.colour}
    extra = iter(c for c in (f"C{i}" for i in range(100)) if c not in own.values())
    return {m: own.get(m) or next(extra) for m in methods}


def write_compare_plots(
    rows: list[dict[str, Any]], out: Path, xmax: float | None = None
) -> list[Path]:
    """``compare-<env>.png`` per env (see the module docstring); returns the files. With
    ``xmax``, every panel's x axis ends there and the files are ``compare-<env>-to-<xmax>.png``
    (a close-up of the first steps, where the curves of short-budget methods lie)."""
    from dirl_cli.core.errors import DirlError
    from dirl_cli.sweep.plots import file_part

    out = Path(out)
    envs = sorted({r["env"] for r in rows})
    pages = {
        env: _pages(sorted({r["task"] for r in rows if r["env"] == env}, key=lambda t: (len(t), t)))
        for env in envs
    }
    n = sum(len(p) for p in pages.values())
    methods = {r["method"] for r in rows}
    if len(methods) > MAX_METHODS:
        raise DirlError(
            f"the curve table has {len(methods):,} methods; a comparison figure shows at most"
            f" {MAX_METHODS}: compare fewer methods per folder"
        )
    if n > MAX_PAGES:
        raise DirlError(
            f"the curve table has {sum(len(t) for p in pages.values() for t in p):,} tasks in"
            f" {len(envs):,} environments, {n:,} figures of {TASKS_PER_PAGE} panels; dirl"
            f" compare draws at most {MAX_PAGES}: compare fewer tasks per folder"
        )
    out.mkdir(parents=True, exist_ok=True)
    names: dict[str, str] = {}  # file name part -> env: two envs never share a file
    written = []
    for env in envs:
        base = file_part(env)
        while names.setdefault(base, env) != env:
            base += "_"
        for page, tasks in enumerate(pages[env], 1):
            name = base if page == 1 else f"{base}-p{page}"
            env_rows = [r for r in rows if r["env"] == env]
            written.append(_compare_figure(env_rows, tasks, out, name, xmax))
    return written


TASKS_PER_PAGE = 12
"""Panels of one comparison figure; more tasks of an env go to further pages (-p2, ...)."""
MAX_PAGES = 3
"""Figures one call draws (each of 12 panels about 2 s of CPU)."""
MAX_METHODS = 20
"""Methods of one comparison (one colour and legend entry each)."""


def _pages(tasks: list[str]) -> list[list[str]]:
    return [tasks[i : i + TASKS_PER_PAGE] for i in range(0, len(tasks), TASKS_PER_PAGE)]


def _compare_figure(env_rows, tasks, out: Path, name: str, xmax: float | None) -> Path:
    from dirl_cli.sweep.plots import new_figure

    chosen = set(tasks)
    env_rows = [r for r in env_rows if r["task"] in chosen]
    methods = sorted({r["method"] for r in env_rows})
    fig = new_figure((3.6 * len(tasks), 3.2))
    axes = fig.subplots(1, len(tasks), squeeze=False)[0]
    colours = method_colours(methods)
    for ax, task in zip(axes, tasks, strict=True):
        for method in methods:
            rs = [r for r in env_rows if r["task"] == task and r["method"] == method]
            _draw(ax, method, rs, colours[method])
        ax.set_title(task)
        ax.set_xlabel("env steps")
        ax.set_ylim(-0.05, 1.05)
        if xmax is not None:
            ax.set_xlim(0, xmax)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("success (fresh rollouts)")
    legend: dict[str, Any] = {}  # every method of any panel, once, in the figure's legend
    for ax in axes:
        for h, label in zip(*ax.get_legend_handles_labels(), strict=True):
            legend.setdefault(label, h)
    width = fig.get_size_inches()[0]
    fig.legend(list(legend.values()), list(legend), fontsize=8, loc="center right")
    fig.tight_layout(rect=(0, 0, 1 - 1.3 / width, 1))
    path = out / (f"compare-{name}.png" if xmax is None else f"compare-{name}-to-{int(xmax)}.png")
    fig.savefig(path, dpi=110)
    return path


def _draw(ax, method: str, rs: list[dict[str, Any]], colour: str) -> None:
    if drawn_as_points(method):
        _draw_points(ax, method, rs, colour)
        return
    per_run: dict[str, list[tuple[float, float]]] = defaultdict(list)
    for r in rs:  # a run is its directory: two budgets of one seed are two runs
        if r["kind"] == "curve":
            per_run[r["run_dir"]].append((_num(r["env_steps"]), _num(r["success"])))
    if not per_run:  # no curve (a run that logs none): its final evaluations as points
        _draw_points(ax, method, rs, colour)
        return
    xs, mean, std = mean_curve(list(per_run.values()))
    ax.plot(xs, mean, color=colour, label=method, drawstyle="steps-post")  # as computed
    lo, hi = np.maximum(mean - std, 0.0), np.minimum(mean + std, 1.0)
    ax.fill_between(xs, lo, hi, color=colour, alpha=0.2, step="post")


def _draw_points(ax, method: str, rs: list[dict[str, Any]], colour: str) -> None:
    finals = [r for r in rs if r["kind"] == "final"]
    xs, ys, es = [], [], []
    for b in sorted({int(_num(r["budget"])) for r in finals}):
        pts = [r for r in finals if int(_num(r["budget"])) == b]
        xs.append(np.mean([_num(r["env_steps"]) for r in pts]))
        ys.append(np.mean([_num(r["success"]) for r in pts]))
        es.append(np.std([_num(r["success"]) for r in pts]))
    if xs:
        ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, color=colour, label=f"{method} (k)")
