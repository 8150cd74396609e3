"""``dirl report``: one self-contained HTML page of a run, or of a ``dirl compare`` /
``dirl sweep`` folder.

The page opens offline: no script, style sheet or font is fetched (the one inline script
only notes the page's load time in ``data-load-ms``), and every picture is an inline
base64 PNG drawn here with matplotlib (Agg). Every string read from the run (names, spec,
targets, stop reasons, settings, table cells) is HTML-escaped. Sections carry fixed ids
(:data:`RUN_SECTIONS`, :data:`FOLDER_SECTIONS`), which the headless-browser test checks.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

RUN_SECTIONS = ("summary", "spec", "graph", "edges", "curves", "trajectories", "settings",
                "provenance")  # fmt: skip
"""The section ids of a run's page, in order."""
FOLDER_SECTIONS = ("summary", "curves", "table", "provenance")
"""The section ids of a comparison's or sweep's page, in order."""
MAX_TEXT = 1 << 20
"""Bytes of one run file (task.yaml, a log) the page reads at most."""
SAMPLE_ROLLOUTS = 20
"""Rollouts drawn on the world's picture (the first of ``dirl eval --plot``'s seed 0)."""

STYLE = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:72em;padding:0 1em;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;border-bottom:1px solid #ccc;padding-bottom:.2em}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto;font-size:.85em}
table{border-collapse:collapse;font-size:.85em}td,th{border:1px solid #ccc;padding:.2em .5em}
th{background:#eee}td.num{text-align:right;font-variant-numeric:tabular-nums}
img{max-width:100%;height:auto}.note{color:#666;font-size:.9em}
tr.path td{font-weight:bold}
"""
LOAD_SCRIPT = (
    "<script>window.addEventListener('load',function(){document.body.setAttribute("
    "'data-load-ms',String(Math.round(performance.now())))});</script>"
)


def esc(value: Any) -> str:
    """``value`` as text, escaped for HTML (quotes included)."""
    return html.escape(str(value), quote=True)


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", bbox_inches="tight")
    return _img(buf.getvalue())


def _img(data: bytes, alt: str = "") -> str:
    return (
        f'<img alt="{esc(alt)}" src="data:image/png;base64,'
        + base64.b64encode(data).decode("ascii")
        + '">'
    )


def _figure(size: tuple[float, float]):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _section(sid: str, title: str, body: str) -> str:
    return f'<section id="{sid}"><h2>{esc(title)}</h2>\n{body}\n</section>\n'


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]], classes=None) -> str:
    head = "".join(f"<th>{esc(h)}</th>" for h in header)
    body = []
    for i, row in enumerate(rows):
        cls = f' class="{esc(classes[i])}"' if classes and classes[i] else ""
        cells = "".join(
            f'<td class="num">{esc(c)}</td>'
            if isinstance(c, (int, float))
            else f"<td>{esc(c)}</td>"
            for c in row
        )
        body.append(f"<tr{cls}>{cells}</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _page(title: str, sections: list[str]) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{esc(title)}</title><style>{STYLE}</style></head>\n"
        f"<body><h1>{esc(title)}</h1>\n{''.join(sections)}{LOAD_SCRIPT}</body></html>\n"
    )


def _read_text(path: Path) -> str:
    with open(path, "rb") as f:
        data = f.read(MAX_TEXT + 1)
    text = data[:MAX_TEXT].decode("utf-8", errors="replace")
    return text + ("\n[... cut at 1 MiB]" if len(data) > MAX_TEXT else "")


def _jsonl(path: Path) -> list[dict[str, Any]]:
    rows = []
    for line in _read_text(path).splitlines():
        try:
            row = json.loads(line)
        except ValueError:
            continue
        if isinstance(row, dict):
            rows.append(row)
    return rows


def _num(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else None


# --------------------------------------------------------------------------- a run


def graph_picture(graph: dict[str, Any], edges: dict[str, Any], path_edges: Sequence[str]) -> str:
    """The abstract graph drawn left to right by depth from the initial vertex: each edge
    labelled with its estimate, 95% interval and env steps (untrained edges dashed), the
    chosen path in red, final vertices ringed."""
    from matplotlib.patches import FancyArrowPatch

    verts = [int(v["id"]) for v in graph.get("vertices", [])]
    es = [(int(e["src"]), int(e["dst"])) for e in graph.get("edges", [])]
    initial, finals = int(graph.get("initial", 0)), {int(f) for f in graph.get("finals", [])}
    depth = {initial: 0}
    frontier = [initial]
    while frontier:
        nxt = []
        for u in frontier:
            for s, d in es:
                if s == u and d not in depth:
                    depth[d] = depth[u] + 1
                    nxt.append(d)
        frontier = nxt
    last = max(depth.values(), default=0)
    for v in verts:
        depth.setdefault(v, last + 1)
    layers: dict[int, list[int]] = {}
    for v in sorted(verts):
        layers.setdefault(depth[v], []).append(v)
    pos = {}
    for d, vs in layers.items():
        for i, v in enumerate(vs):
            pos[v] = (d * 3.0, (i - (len(vs) - 1) / 2) * 2.0)
    width = max(6.0, 2.2 * (max(layers, default=0) + 1))
    height = max(3.0, 1.3 * max((len(vs) for vs in layers.values()), default=1))
    fig = _figure((width, height))
    ax = fig.add_subplot()
    chosen = set(path_edges)
    for s, d in es:
        key = f"{s}-{d}"
        rec = edges.get(key)
        on_path = key in chosen
        arrow = FancyArrowPatch(
            pos[s], pos[d], arrowstyle="-|>", mutation_scale=14, shrinkA=14, shrinkB=14,
            color="#d62728" if on_path else ("#555" if rec else "#aaa"),
            linewidth=2.5 if on_path else 1.2, linestyle="-" if rec else "--",
            connectionstyle="arc3,rad=0.08",
        )  # fmt: skip
        ax.add_patch(arrow)
        if rec is not None:
            lo, hi = rec.ci95
            label = f"p={rec.estimate:.2f} [{lo:.2f},{hi:.2f}]\n{rec.env_steps:,} steps"
        else:
            label = "not trained"
        (x0, y0), (x1, y1) = pos[s], pos[d]
        ax.annotate(label, ((x0 + x1) / 2, (y0 + y1) / 2), ha="center", va="center",
                    fontsize=7, color="#d62728" if on_path else "#333", zorder=5,
                    bbox={"facecolor": "white", "alpha": 0.85, "edgecolor": "none", "pad": 1})  # fmt: skip
    for v, (x, y) in pos.items():
        ax.scatter([x], [y], s=600, c="#fff", edgecolors="#222", linewidths=1.5, zorder=3)
        if v in finals:
            ax.scatter([x], [y], s=900, facecolors="none", edgecolors="#222", zorder=3)
        ax.annotate(f"u{v}", (x, y), ha="center", va="center", fontsize=9, zorder=4)
    xs = [p[0] for p in pos.values()] or [0.0]
    ys = [p[1] for p in pos.values()] or [0.0]
    ax.set_xlim(min(xs) - 1.5, max(xs) + 1.5)
    ax.set_ylim(min(ys) - 1.5, max(ys) + 1.5)
    ax.set_axis_off()
    return _png(fig)


def _edge_curves(run: Any) -> str:
    """One panel per trained edge: the learner's rollout success (and, where logged, its
    check success and closest approach) against the edge's env steps."""
    record = run.record
    recs = [r for r in record.edges.values() if r.log]
    if not recs:
        return ""
    cols = min(3, len(recs))
    rows = math.ceil(len(recs) / cols)
    fig = _figure((4.2 * cols, 2.8 * rows))
    for i, rec in enumerate(recs):
        ax = fig.add_subplot(rows, cols, i + 1)
        try:
            log = _jsonl(run.file(rec.log))
        except (OSError, ValueError):
            log = []
        log = [r for r in log if _num(r.get("env_steps")) is not None]
        x = [r["env_steps"] for r in log]
        for field, style in (("success_rate", "-"), ("check_success", "o")):
            pts = [(a, _num(r.get(field))) for a, r in zip(x, log, strict=True)]
            pts = [(a, b) for a, b in pts if b is not None]
            if pts:
                ax.plot(*zip(*pts, strict=True), style, label=field, markersize=3)
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(f"u{rec.src} -> u{rec.dst}: {rec.target}"[:60], fontsize=8, parse_math=False)
        ax.set_xlabel("env steps (edge)", fontsize=7)
        ax.tick_params(labelsize=7)
        closest = [(a, _num(r.get("closest"))) for a, r in zip(x, log, strict=True)]
        closest = [(a, b) for a, b in closest if b is not None]
        if closest:
            ax2 = ax.twinx()
            ax2.plot(*zip(*closest, strict=True), color="#999", linewidth=0.8, label="closest")
            ax2.tick_params(labelsize=6)
            ax2.set_ylabel("closest approach", fontsize=6)
        ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    return _png(fig)


def _run_curve(rows: list[dict[str, Any]]) -> str:
    """The run's learning curve (``curve.jsonl``): judged success with its interval
    against env steps."""
    pts = [(r["env_steps"], r["success"], *r["ci95"]) for r in rows if _judged_row(r)]
    if not pts:
        return ""
    fig = _figure((6, 3))
    ax = fig.add_subplot()
    x, y, lo, hi = (list(c) for c in zip(*pts, strict=True))
    ax.fill_between(x, lo, hi, alpha=0.25)
    ax.plot(x, y, "o-" if len(x) > 1 else "o", markersize=4)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("env steps")
    ax.set_ylabel("judged success (95% CI)")
    fig.tight_layout()
    return _png(fig)


def _trajectories(run_dir: Path, trust_code: bool) -> str:
    """Sample rollouts on the world's picture (``dirl eval --plot``'s picture), or one line
    saying why there is none."""
    import tempfile

    from dirl_cli.core.errors import DirlError
    from dirl_cli.lifecycle.evaluate import IncompleteRunError, evaluate, load_run
    from dirl_cli.plots import check_plottable, plot_run

    try:  # a damaged run is an error (one line), as in every command that opens a run
        run = load_run(run_dir, trust_code=trust_code)
    except IncompleteRunError as e:
        return f'<p class="note">no rollouts: {esc(str(e).splitlines()[0])}</p>'
    try:
        check_plottable(run)
        res = evaluate(run, SAMPLE_ROLLOUTS, 0, keep=True)
        with tempfile.TemporaryDirectory() as tmp:
            out = plot_run(run, res, Path(tmp) / "trajectories.png")
            data = out.read_bytes()
    except DirlError as e:
        return f'<p class="note">no picture: {esc(str(e).splitlines()[0])}</p>'
    finally:
        run.close()
    lo, hi = res.ci95
    return (
        f'<p class="note">{res.episodes} fresh rollouts (seed 0, horizon {res.horizon}): '
        f"{res.successes} satisfy the spec ({res.rate:.3f}, 95% CI [{lo:.3f}, {hi:.3f}]).</p>"
        + _img(data, "sample rollouts on the world")
    )


def _judged_row(row: dict[str, Any]) -> bool:
    """Whether a curve row has the numbers the summary shows."""
    ci = row.get("ci95")
    return (
        all(_num(row.get(k)) is not None for k in ("success", "episodes", "env_steps"))
        and isinstance(ci, list) and len(ci) == 2 and all(_num(x) is not None for x in ci)
    )  # fmt: skip


def run_report(run_dir: Path, trust_code: bool = False) -> str:
    """The HTML page of one run directory."""
    from dirl_cli.run.run import Run

    run_dir = Path(run_dir)
    run = Run.open(run_dir)
    m = run.record
    run.check_paths()
    curve_path = run.curve_file
    curve = _jsonl(curve_path) if curve_path.is_file() else []
    judged = curve[-1] if curve and _judged_row(curve[-1]) else None
    sections = []
    summary = [
        ("method", m.method), ("status", m.status), ("seed", m.seed),
        ("env steps", f"{m.total_env_steps:,}"),
    ]  # fmt: skip
    if m.path:
        summary.append(("chosen path", " -> ".join(f"u{u}" for u in m.path)))
    if m.path_lower_bound is not None:
        summary.append(("path estimate (lower bound)", f"{m.path_lower_bound:.4f}"))
    if judged is not None:
        lo, hi = judged["ci95"]
        wins = round(float(judged["success"]) * float(judged["episodes"]))
        summary.append((
            "judged success",
            f"{float(judged['success']):.3f} [95% CI {float(lo):.3f}, {float(hi):.3f}] "
            f"({wins}/{judged['episodes']} rollouts judged by the spec's monitor, at "
            f"{int(judged['env_steps']):,} env steps)",
        ))  # fmt: skip
    else:
        summary.append(("judged success", "none: the run has no learning-curve row"))
    sections.append(_section("summary", "Summary", _table(["", ""], summary)))
    sections.append(_section("spec", "Specification", f"<pre>{esc(m.spec)}</pre>"))
    sections.append(_section(
        "graph", "Abstract graph (estimates, 95% intervals, env steps; chosen path in red)",
        graph_picture(m.graph, m.edges, m.path_edges or []),
    ))  # fmt: skip
    path = set(m.path_edges or [])
    erows, classes = [], []
    for k, r in m.edges.items():
        erows.append([f"u{r.src} -> u{r.dst}", r.target, r.safety, round(r.estimate, 4),
                      f"[{r.ci95[0]:.3f}, {r.ci95[1]:.3f}]", f"{r.successes}/{r.episodes}",
                      r.env_steps, r.iterations, r.stop or ""])  # fmt: skip
        classes.append("path" if k in path else "")
    sections.append(_section(
        "edges", "Edges (the chosen path's in bold)",
        _table(["edge", "target", "safety", "estimate", "95% CI", "successes", "env steps",
                "iterations", "learner stop"], erows, classes)
        if erows else '<p class="note">this method trains no edges</p>',
    ))  # fmt: skip
    curves = _edge_curves(run)
    whole = _run_curve(curve)
    sections.append(_section(
        "curves", "Learning curves",
        (("<h3>per edge (the learner's rollouts)</h3>" + curves) if curves else "")
        + (("<h3>the run (judged success)</h3>" + whole) if whole else "")
        or '<p class="note">no learning-curve rows</p>',
    ))  # fmt: skip
    sections.append(_section("trajectories", "Sample rollouts", _trajectories(run_dir, trust_code)))
    task_text = _read_text(run.task_file)
    env_text = _read_text(run.env_file)
    sections.append(_section(
        "settings", "Settings",
        f"<h3>task.yaml</h3><pre>{esc(task_text)}</pre><h3>env.yaml</h3><pre>{esc(env_text)}</pre>",
    ))  # fmt: skip
    prov = [("run directory", str(run_dir.resolve())), ("created", m.created),
            ("seed", m.seed), ("task.yaml sha256", m.task_sha256 or ""),
            ("env.yaml sha256", m.env_sha256 or ""), ("format", m.format)]  # fmt: skip
    prov += [(f"version: {k}", v) for k, v in sorted(m.versions.items())]
    prov += [(f"edge {k} weights sha256", r.weights_sha256) for k, r in m.edges.items()]
    sections.append(_section("provenance", "Provenance", _table(["", ""], prov)))
    return _page(f"dirl run {m.name}", sections)


# --------------------------------------------------------------------------- a folder


def is_folder(path: Path) -> bool:
    """Whether ``path`` is a ``dirl compare`` or ``dirl sweep`` folder (has results.csv)."""
    return (Path(path) / "results.csv").is_file() and not (Path(path) / "manifest.json").exists()


def folder_report(folder: Path) -> str:
    """The HTML page of a comparison or sweep folder: its curves (drawn again from its
    tables: the Figure-3 panels of ``dirl compare``, or ``dirl sweep``'s plots) and its
    results table."""
    import tempfile

    from dirl_cli.sweep.compare import CURVES, read_curves, write_compare_plots
    from dirl_cli.sweep.plots import write_plots
    from dirl_cli.sweep.results import read_csv

    folder = Path(folder)
    results = read_csv(folder / "results.csv")
    is_cmp = (folder / CURVES).is_file()
    with tempfile.TemporaryDirectory() as tmp:
        if is_cmp:
            files = write_compare_plots(read_curves(folder / CURVES), Path(tmp))
        else:
            files = write_plots(results, Path(tmp))
        pictures = "".join(_img(p.read_bytes(), p.name) for p in files)
    ok = [r for r in results if r.get("status") == "ok"]
    tasks = sorted({r.get("task", "") for r in results})
    methods = sorted({r.get("method", "") for r in results})
    summary = [("kind", "dirl compare" if is_cmp else "dirl sweep"), ("runs", len(results)),
               ("ok", len(ok)), ("tasks", ", ".join(tasks)), ("methods", ", ".join(methods))]  # fmt: skip
    cols = ["task", "method", "seed", "budget", "env_steps", "success", "ci95_low",
            "ci95_high", "episodes", "status", "error"]  # fmt: skip
    sections = [
        _section("summary", "Summary", _table(["", ""], summary)),
        _section("curves", "Curves (success against env steps; Figure 3 of the paper)"
                 if is_cmp else "Curves", pictures or '<p class="note">no rows to draw</p>'),
        _section("table", "Results", _table(cols, [[r.get(c, "") for c in cols] for r in results])),
    ]  # fmt: skip
    runs = sorted({r.get("run_dir", "") for r in results})
    prov = [("folder", str(folder.resolve()))] + [("run", r) for r in runs]
    sections.append(_section("provenance", "Provenance", _table(["", ""], prov)))
    return _page(f"dirl {'compare' if is_cmp else 'sweep'} {folder.name}", sections)


def write_report(source: Path, out: Path, trust_code: bool = False) -> Path:
    """Write the page of ``source`` (a run directory, or a compare or sweep folder) to
    ``out``; returns ``out``."""
    from dirl_cli.run import checkpoint as ck

    text = folder_report(source) if is_folder(source) else run_report(source, trust_code)
    out.parent.mkdir(parents=True, exist_ok=True)
    ck.atomic_write_text(out, text)
    return out
