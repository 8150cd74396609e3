"""Export of a stateless policy (a method whose registry entry says ``export:
"network"``, TLTL: one network): ``policy.pt`` (TorchScript, obs -> action) or
``policy.onnx``, with ``manifest.json``.

A method whose entry says ``export: None`` (SPECTRL: networks switched by its task
monitor; QRM, CRM, HRM: the reward machine's state) is refused in one line, the entry's
``no_export`` (:func:`refuse_unless_exportable`).
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import DirlError, UsageError
from dirl_cli.run import checkpoint as ck


def export_plain(run: Any, out_dir: Path, fmt: str, dtype: str, verify: int) -> dict[str, Any]:
    """Write the run's one network; verify it on ``verify`` x 50 observations of rollouts."""
    import torch

    from dirl_cli.export.torchscript import DTYPES, script, torch_policy

    if dtype not in DTYPES:
        raise UsageError(f"--dtype must be one of {', '.join(DTYPES)}, got `{dtype}`")
    mlp = run.policy.net.network(0)
    tdtype = DTYPES[dtype] if fmt == "torchscript" else torch.float32
    module = torch_policy(mlp, tdtype)
    sim = run.bound.sim
    manifest: dict[str, Any] = {
        "name": run.record.name,
        "run": str(run.run_dir),
        "method": run.record.method,
        "format": fmt,
        "obs_dim": sim.obs_dim,
        "act_dim": sim.act_dim,
        "call": "action = policy(obs)  # obs (n, obs_dim) float -> action (n, act_dim)",
        "spec": run.record.spec,
    }
    if verify > 0:
        from dirl_cli.lifecycle.evaluate import rollout

        rng = np.random.default_rng(0)
        traj, _, _ = rollout(run, verify, 50, rng)
        obs = traj.reshape(-1, traj.shape[-1])
        want = run.policy.net.forward(obs, np.zeros(len(obs), dtype=np.int64))[0]
        with torch.no_grad():
            got = module(torch.as_tensor(obs, dtype=tdtype)).double().numpy()
        err = float(np.abs(got - want).max())
        manifest["verified"] = {"observations": len(obs), "max_action_error": err}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    text = json.dumps(manifest, indent=2) + "\n"
    if fmt == "torchscript":
        buf = io.BytesIO()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            torch.jit.save(script(module), buf, _extra_files={"dirl.json": text})
        ck.atomic_write_bytes(out_dir / "policy.pt", buf.getvalue())
    else:
        buf = io.BytesIO()
        example = torch.zeros((1, sim.obs_dim), dtype=torch.float32)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            torch.onnx.export(
                module,
                (example,),
                buf,
                input_names=["obs"],
                output_names=["action"],
                dynamic_axes={"obs": {0: "n"}, "action": {0: "n"}},
                dynamo=False,
            )
        ck.atomic_write_bytes(out_dir / "policy.onnx", buf.getvalue())
    ck.atomic_write_text(out_dir / "manifest.json", text)
    return manifest


def refuse_unless_exportable(method: str) -> str:
    """How runs of ``method`` export (its entry's ``export``); a one-line DirlError where
    they do not."""
    from dirl_cli.core.registry import method_entry

    entry = method_entry(method)
    if entry.export is None:
        raise DirlError(f"dirl export: {entry.no_export or f'method {method} cannot be exported'}")
    return entry.export
