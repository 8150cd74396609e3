"""``dirl export``: the learned path policy as files that run without dirl.

Two formats:

* **TorchScript** (``path_policy.pt``): one self-contained file that runs the whole path
  policy of the paper's Section 4.2 with a plain ``torch.jit.load``: the edge policies of
  the chosen path *and* the edge switching, for which the target predicate of every path
  edge is compiled into the module. Interface::

      action, stage, steps = policy(obs, stage)          # call once per env step
      action, stage, steps = policy(obs, stage, steps)   # PathPolicy's exact bookkeeping

  ``obs`` is one observation ``(obs_dim,)`` or a batch ``(n, obs_dim)``; ``stage`` the
  int64 stage of each rollout (0 at the start; ``num_stages`` once the path is complete).
  The module first advances the stage when the current stage's target holds at ``obs``,
  then returns the action of the (new) stage's edge policy, zeros once the path is
  complete. As in :class:`~dirl_cli.planning.path_policy.PathPolicy`, the first edge may
  complete at once, every later one needs at least one step in its stage: ``steps``
  counts them (the returned ``steps`` includes the step about to be taken). Left out,
  every stage is taken to have had its step, which is exact when the module is called
  once per environment step from stage 0.
* **ONNX** (``edge-<k>.onnx`` per path edge, ``target-<k>.onnx`` per target predicate when
  it compiles, ``manifest.json``): the manifest describes the path (stages, the target
  and safety predicates as SPECTRL text, the targets also as *programs*, the observation
  layout, the action bounds) so that any runtime can switch edges itself.

**Predicate programs.** The switching needs every target's quantitative value outside
numpy. Each atom's bound predicate is a program (:mod:`dirl_cli.predicates.program`: an
expression over observation coordinates), or has a ``primitive()`` method giving one; the
connectives join them (``&`` min, ``|`` max, ``!`` neg, ``true``/``false`` +-inf). The
program is then run by the torch interpreter (:mod:`~dirl_cli.export.torchscript`) and the
ONNX one (:mod:`~dirl_cli.export.onnx`), and written into the manifest in its JSON form.
Nothing here knows a predicate by name or by observation offset. An atom without a program
cannot be exported to TorchScript (a :class:`~dirl_cli.core.errors.DirlError` names it); the
ONNX export then keeps its edge policies and leaves that target's model out. Every
program is checked against its numpy predicate on the observations of sample rollouts
(:mod:`~dirl_cli.export.verify`) before anything is written.

The package: ``programs.py`` (atoms -> programs), ``path.py`` (the stages and the shared
manifest), ``verify.py``, ``torchscript.py``, ``onnx.py``.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dirl_cli.core.errors import UsageError
from dirl_cli.export.onnx import export_onnx, onnx_modules
from dirl_cli.export.path import EXPORT_FORMAT, MANIFEST_FILE, ExportedPath, prepare
from dirl_cli.export.programs import UnsupportedAtom, atom_program, pred_program
from dirl_cli.export.torchscript import DTYPES, TORCHSCRIPT_FILE, build_module, export_torchscript
from dirl_cli.run.run import Run

FORMATS = ("torchscript", "onnx")

__all__ = [
    "DTYPES",
    "EXPORT_FORMAT",
    "FORMATS",
    "MANIFEST_FILE",
    "TORCHSCRIPT_FILE",
    "ExportedPath",
    "UnsupportedAtom",
    "atom_program",
    "build_module",
    "export_onnx",
    "export_run",
    "export_torchscript",
    "pred_program",
    "prepare",
    "stage_summary",
]


def export_run(
    run_dir: str | Path,
    fmt: str = "torchscript",
    out_dir: str | Path | None = None,
    *,
    dtype: str = "float32",
    verify: int = 32,
    trust_code: bool = False,
) -> tuple[Path, dict[str, Any]]:
    """Load a complete run and export its path policy; returns (directory, manifest).

    The default output folder is ``RUN/export/FORMAT``; an output folder inside the run
    that a symlink leads out of it is refused (export writes only where it says)."""
    from dirl_cli.lifecycle.evaluate import load_run

    if fmt not in FORMATS:
        raise UsageError(f"--format must be `torchscript` or `onnx`, got `{fmt}`")
    if verify < 0:
        raise UsageError("--verify must be a non-negative number of rollouts")
    if fmt == "onnx":
        onnx_modules()  # fail before loading anything
        if dtype != "float32":
            raise UsageError("ONNX models are float32; --dtype applies to TorchScript only")
    from dirl_cli.export.plain import export_plain, refuse_unless_exportable

    saved = Run.open(run_dir)
    how = refuse_unless_exportable(saved.record.method)
    run = load_run(run_dir, trust_code=trust_code)
    out = Path(out_dir) if out_dir is not None else saved.export_folder(fmt)
    if how == "network":  # one network, no path: a plain MLP export
        try:
            saved.check_output_folder(out)
            return out, export_plain(run, out, fmt, dtype, verify)
        finally:
            run.close()
    try:
        saved.check_output_folder(out)
    except BaseException:
        run.close()
        raise
    try:
        if fmt == "torchscript":
            manifest = export_torchscript(run, out, dtype=dtype, verify=verify)
        else:
            manifest = export_onnx(run, out, verify=verify)
    finally:
        run.close()
    return out, manifest


def stage_summary(stages: Sequence[dict[str, Any]]) -> list[str]:
    """One line per stage, for the CLI."""
    return [
        f"stage {s['stage']}: edge {s['edge']} until {s['target']}"
        + ("" if set(s["safety"].split(" then ")) == {"true"} else f" (safe: {s['safety']})")
        for s in stages
    ]
