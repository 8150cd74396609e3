"""``dirl report RUN``: one self-contained HTML page of a run, or of a compare or sweep folder."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import TrustCode, console, need_extra


def register(app: typer.Typer) -> None:
    @app.command("report")
    def report_cmd(
        source: Annotated[
            Path,
            typer.Argument(
                help="A run directory (`dirl train`), or a `dirl compare` / `dirl sweep` folder."
            ),
        ],
        out: Annotated[
            Path | None,
            typer.Option("--out", "-o", help="The HTML file (default: SOURCE/report.html)."),
        ] = None,
        trust_code: TrustCode = False,
    ) -> None:
        """Write one offline HTML page of a run or of a compare/sweep folder.

        A run's page: the spec, the graph with each edge's estimate, interval and env steps
        and the chosen path, the learning curves, sample rollouts on the world, the judged
        success, the settings and provenance; a folder's: its curves and results table
        (docs/report.md).
        """
        from dirl_cli.core.errors import DirlError, UsageError

        if not source.is_dir():
            raise DirlError(f"{source}: not a run directory or a compare/sweep folder")
        need_extra("matplotlib", "plot", "dirl report")
        target = out if out is not None else source / "report.html"
        if target.suffix.lower() not in (".html", ".htm"):
            raise UsageError(f"{target}: --out needs an .html file name")
        from dirl_cli.views.report import write_report

        write_report(source, target, trust_code=trust_code)
        console.print(f"wrote {target}", markup=False, highlight=False)
