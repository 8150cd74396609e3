"""``dirl export RUN``: the learned path policy as TorchScript or ONNX files."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from dirl_cli.cli.common import TrustCode, console


def register(app: typer.Typer) -> None:
    @app.command("export")
    def export_cmd(
        run_dir: Annotated[Path, typer.Argument(help="A run directory written by `dirl train`.")],
        fmt: Annotated[
            str,
            typer.Option(
                "--format", help="`torchscript` (one file, switching included) or `onnx`."
            ),
        ] = "torchscript",
        out: Annotated[
            Path | None,
            typer.Option("-o", "--output", help="Output directory (default RUN/export/FORMAT)."),
        ] = None,
        dtype: Annotated[
            str, typer.Option("--dtype", help="TorchScript float type: `float32` or `float64`.")
        ] = "float32",
        verify: Annotated[
            int,
            typer.Option(
                "--verify",
                help="Rollouts that check the export against dirl's path policy (0: none).",
            ),
        ] = 32,
        trust_code: TrustCode = False,
    ) -> None:
        """Export the path policy of a trained run for use without dirl."""
        from dirl_cli.export import export_run, stage_summary

        out_dir, manifest = export_run(
            run_dir, fmt, out, dtype=dtype, verify=verify, trust_code=trust_code
        )
        from rich.markup import escape

        from dirl_cli.core.errors import one_line

        files = sorted(one_line(p.name) for p in out_dir.iterdir() if p.is_file())

        name = one_line(manifest["name"], 200)

        if "stages" not in manifest:  # a stateless policy (TLTL): one network
            v = manifest.get("verified")
            console.print(
                f"{name}: {fmt} export of the {one_line(manifest['method'], 40)} policy in "
                f"{one_line(out_dir)}"
                + (
                    f"; checked on {v['observations']:,} observations, max action error "
                    f"{v['max_action_error']:.2e}"
                    if v
                    else ""
                ),
                markup=False,
                highlight=False,
            )
            console.print("wrote " + ", ".join(files), markup=False, highlight=False)
            return

        console.print(
            f"[bold]{escape(name)}[/]: {fmt} export of path "
            + " -> ".join(f"u{u}" for u in manifest["path"])
            + f" in {escape(one_line(out_dir))}",
            markup=True,
        )
        for line in stage_summary(manifest["stages"]):
            console.print(f"  {one_line(line)}", markup=False, highlight=False)
        for st in manifest["stages"]:
            if st.get("target_unsupported"):
                console.print(
                    f"  note: stage {st['stage']} has no target model: "
                    + one_line(st["target_unsupported"], 300),
                    markup=False,
                    highlight=False,
                )
        v = manifest.get("verified")
        if v and "stage_mismatches" in v:
            console.print(
                f"  checked on {v['episodes']} rollouts ({v['steps']:,} steps) against dirl's path "
                f"policy: {v['stage_mismatches']} stage mismatches, max action error "
                f"{v['max_action_error']:.2e}",
                markup=False,
                highlight=False,
            )
        elif v:
            text = f"  checked on {v['programs_checked_on']:,} observations of sample rollouts: "
            if "onnxruntime_max_action_error" in v:
                act, val = v["onnxruntime_max_action_error"], v["onnxruntime_max_target_error"]
                text += (
                    f"onnxruntime's actions within {act:.1e} of dirl's, targets within {val:.1e}"
                )
            else:
                text += "target programs match the predicates (onnxruntime would check the models)"
            console.print(text, markup=False, highlight=False)
        console.print("wrote " + ", ".join(files), markup=False, highlight=False)
