"""TorchScript export: one file with the edge policies and the edge switching.

The targets are :class:`ProgramValue` modules, the torch interpreter of a predicate
program: it runs the program's linearised steps
(:func:`~dirl_cli.predicates.program.linearize`), so one class serves every predicate and
``torch.jit.script`` compiles it into the saved file (loading it needs torch alone).
"""

from __future__ import annotations

import io
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dirl_cli.core.errors import UsageError
from dirl_cli.export.path import MANIFEST_FILE, ExportedPath, common_manifest, prepare
from dirl_cli.export.verify import check_programs, compare, sample_rollouts
from dirl_cli.predicates.program import Expr, linearize
from dirl_cli.run import checkpoint as ck

TORCHSCRIPT_FILE = "path_policy.pt"
DTYPES = {"float32": torch.float32, "float64": torch.float64}
# the opcodes of ProgramValue.forward, in its order (every operation of predicates.program.OPS)
OPCODES = ("obs", "const", "add", "sub", "mul", "min", "max", "neg", "abs", "sqrt", "if_positive")


class ProgramValue(torch.nn.Module):
    """A predicate program as a module: observations (n, obs_dim) -> values (n,)."""

    def __init__(self, expr: Expr):
        super().__init__()
        steps = linearize(expr)
        self.ops = [OPCODES.index(s.op) for s in steps]
        self.a = [s.args[0] if s.args else -1 for s in steps]
        self.b = [s.args[1] if len(s.args) > 1 else -1 for s in steps]
        self.c = [s.args[2] if len(s.args) > 2 else -1 for s in steps]
        self.values = [float(s.value) for s in steps]
        self.index = [int(s.value) if s.op == "obs" else -1 for s in steps]

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        n = obs.size(0)
        r: list[torch.Tensor] = []
        for k in range(len(self.ops)):
            op, a, b = self.ops[k], self.a[k], self.b[k]
            if op == 0:  # obs
                v = obs[:, self.index[k]]
            elif op == 1:  # const
                v = torch.full((n,), self.values[k], dtype=obs.dtype, device=obs.device)
            elif op == 2:  # add
                v = r[a] + r[b]
            elif op == 3:  # sub
                v = r[a] - r[b]
            elif op == 4:  # mul
                v = r[a] * r[b]
            elif op == 5:  # min
                v = torch.minimum(r[a], r[b])
            elif op == 6:  # max
                v = torch.maximum(r[a], r[b])
            elif op == 7:  # neg
                v = -r[a]
            elif op == 8:  # abs
                v = torch.abs(r[a])
            elif op == 9:  # sqrt
                v = torch.sqrt(r[a])
            else:  # if_positive
                v = torch.where(r[a] > 0.0, r[b], r[self.c[k]])
            r.append(v)
        return r[-1]


def torch_program(expr: Expr) -> torch.nn.Module:
    """A module mapping observations (n, obs_dim) to the program's values (n,)."""
    return ProgramValue(expr)


def torch_policy(policy: Any, dtype: torch.dtype) -> torch.nn.Module:
    """:func:`~dirl_cli.algos.nets.to_torch_module` in ``dtype``, weights copied from float64."""
    from dirl_cli.algos.nets import to_torch_module

    m = to_torch_module(policy).to(dtype)
    with torch.no_grad():
        for name in ("obs_mean", "obs_std", "act_low", "act_high"):
            getattr(m, name).copy_(torch.as_tensor(getattr(policy, name), dtype=dtype))
        for lin, w, b in zip(m.layers, policy.weights, policy.biases, strict=True):
            lin.weight.copy_(torch.as_tensor(w, dtype=dtype))
            lin.bias.copy_(torch.as_tensor(b, dtype=dtype))
    return m.eval()


class PathPolicyModule(torch.nn.Module):
    """The path policy with its edge switching (see the module docstring for the interface)."""

    def __init__(
        self,
        policies: list[torch.nn.Module],
        targets: list[torch.nn.Module],
        obs_dim: int,
        act_dim: int,
        act_low: np.ndarray,
        act_high: np.ndarray,
        dtype: torch.dtype,
        metadata: str = "{}",
    ):
        super().__init__()
        if len(policies) != len(targets) or not policies:
            raise ValueError("one target per edge policy, at least one edge")
        self.policies = torch.nn.ModuleList(policies)
        self.targets = torch.nn.ModuleList(targets)
        self.num_stages = len(policies)
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        self.register_buffer("act_low", torch.as_tensor(act_low, dtype=dtype))
        self.register_buffer("act_high", torch.as_tensor(act_high, dtype=dtype))
        self.metadata = metadata

    def forward(
        self, obs: torch.Tensor, stage: torch.Tensor, steps: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        single = obs.dim() == 1
        x = obs.to(self.act_low.dtype).reshape(-1, self.obs_dim)
        n = x.size(0)
        st = stage.to(torch.long).reshape(-1)
        if st.size(0) == 1:  # one stage for the whole batch
            st = st.expand(n)
        if st.size(0) != n:
            raise ValueError("stage needs one entry per observation (or one for all)")
        if steps is None:
            k = torch.ones_like(st)
        else:
            k = steps.to(torch.long).reshape(-1)
            if k.size(0) == 1:
                k = k.expand(n)
            if k.size(0) != n:
                raise ValueError("steps needs one entry per observation (or one for all)")
        value = torch.zeros(n, dtype=x.dtype, device=x.device)
        for j, target in enumerate(self.targets):
            value = torch.where(st == j, target(x), value)
        hit = (st < self.num_stages) & ((st == 0) | (k > 0)) & (value > 0.0)
        st = st + hit.to(torch.long)
        k = torch.where(hit, torch.zeros_like(k), k)
        action = torch.zeros(n, self.act_dim, dtype=x.dtype, device=x.device)
        for j, policy in enumerate(self.policies):
            action = torch.where((st == j).unsqueeze(1), policy(x), action)
        k = k + (st < self.num_stages).to(torch.long)
        if single:
            return action.reshape(self.act_dim), st.reshape(()), k.reshape(())
        return action, st, k


def build_module(ep: ExportedPath, dtype: torch.dtype = torch.float32, metadata: str = "{}"):
    """The scripted :class:`PathPolicyModule`; raises the first :class:`~dirl_cli.export.programs.UnsupportedAtom`."""
    for why in ep.unsupported:
        if why is not None:
            raise why
    sim = ep.run.bound.sim
    policies = [torch_policy(p, dtype) for p in ep.run.policies]
    targets = [torch_program(node) for node in ep.programs]
    module = PathPolicyModule(
        policies,
        targets,
        int(sim.obs_dim),
        int(sim.act_dim),
        np.asarray(sim.act_low, dtype=float),
        np.asarray(sim.act_high, dtype=float),
        dtype,
        metadata,
    ).eval()
    for p in module.parameters():
        p.requires_grad_(False)
    return script(module)


def script(module: torch.nn.Module):
    """``torch.jit.script``, quietly: torch >= 2.10 deprecates TorchScript but still runs it."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return torch.jit.script(module)


def export_torchscript(
    run: Any, out_dir: Path, *, dtype: str = "float32", verify: int = 32, seed: int = 0
) -> dict[str, Any]:
    """Write ``out_dir/path_policy.pt`` (+ ``manifest.json``); returns the manifest."""
    if dtype not in DTYPES:
        raise UsageError(f"--dtype must be one of {', '.join(DTYPES)}, got `{dtype}`")
    ep = prepare(run)
    tdtype = DTYPES[dtype]
    manifest = common_manifest(ep, "torchscript")
    manifest["stages"] = ep.stages
    manifest["torchscript"] = {
        "file": TORCHSCRIPT_FILE,
        "dtype": dtype,
        "call": "action, stage, steps = policy(obs, stage[, steps])",
        "inputs": {
            "obs": "(obs_dim,) or (n, obs_dim) float",
            "stage": "() or (n,) int64, 0 at the start",
            "steps": "optional, () or (n,) int64: steps taken in the current stage",
        },
        "outputs": {
            "action": "(act_dim,) or (n, act_dim)",
            "stage": "the stage after switching",
            "steps": "steps in that stage, counting the step about to be taken",
        },
    }
    module = build_module(ep, tdtype, "{}")
    if verify > 0:
        traj, stages, actions, lengths = sample_rollouts(run, verify, seed)
        check_programs(ep, traj.reshape(-1, traj.shape[-1]))
        manifest["verified"] = {
            "against": "dirl PathPolicy, rollouts from the start distribution",
            "seed": seed,
            **compare(module, traj, stages, actions, lengths, tdtype),
        }
    text = json.dumps(manifest, indent=2, allow_nan=True) + "\n"
    module = build_module(ep, tdtype, text)  # the file carries its own manifest
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.jit.save(module, buf, _extra_files={"dirl.json": text})
    ck.atomic_write_bytes(out_dir / TORCHSCRIPT_FILE, buf.getvalue())
    ck.atomic_write_text(out_dir / MANIFEST_FILE, text)
    return manifest
