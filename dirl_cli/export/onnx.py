"""ONNX export: ``edge-<k>.onnx`` per path edge, ``target-<k>.onnx`` per target that has a
program, and ``manifest.json`` (the switching is left to the runtime, as the manifest says).

Both kinds of model are small graphs built here with ``onnx.helper``: the edge policy's
layers, and the ONNX interpreter of a target's program (one node per step of
:func:`~dirl_cli.predicates.program.linearize`, the steps the numpy and torch interpreters run).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from dirl_cli.core.errors import DirlError
from dirl_cli.export.path import MANIFEST_FILE, ExportedPath, common_manifest, prepare
from dirl_cli.export.verify import check_programs, sample_rollouts
from dirl_cli.predicates.program import Expr, compile_numpy, linearize, obs_dims
from dirl_cli.run import checkpoint as ck

ONNX_OPSET = 17
ONNX_IR_VERSION = 8  # what opset 17 needs; old runtimes load it too


def onnx_modules():
    try:
        import onnx
        from onnx import TensorProto, helper, numpy_helper
    except ImportError:
        raise DirlError(
            'ONNX export needs the optional `onnx` extra: pip install "dirl[onnx]" '
            "(or pip install onnx onnxruntime)"
        ) from None
    return onnx, TensorProto, helper, numpy_helper


class _Graph:
    """A tiny builder of ONNX graphs: constants become initializers, names are generated."""

    def __init__(self, helper, numpy_helper):
        self.h, self.nh = helper, numpy_helper
        self.nodes: list[Any] = []
        self.inits: list[Any] = []
        self.count = 0

    def name(self, stem: str) -> str:
        self.count += 1
        return f"{stem}_{self.count}"

    def const(self, value: Any, dtype=np.float32) -> str:
        n = self.name("c")
        self.inits.append(self.nh.from_array(np.asarray(value, dtype=dtype), n))
        return n

    def op(self, op_type: str, *inputs: str, out: str | None = None, **attrs: Any) -> str:
        out = out or self.name(op_type.lower())
        self.nodes.append(self.h.make_node(op_type, list(inputs), [out], **attrs))
        return out


def _onnx_policy(g: _Graph, policy: Any, obs: str, out: str) -> str:
    x = g.op("Div", g.op("Sub", obs, g.const(policy.obs_mean)), g.const(policy.obs_std))
    n = len(policy.weights)
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases, strict=True)):
        x = g.op("Gemm", x, g.const(w), g.const(b), transB=1)
        if i < n - 1:
            x = g.op("Relu" if policy.activation == "relu" else "Tanh", x)
    if getattr(policy, "head", "box") == "heading":
        return _onnx_heading(g, g.op("Tanh", x), out)
    low = np.asarray(policy.act_low, dtype=np.float64)
    half = 0.5 * (np.asarray(policy.act_high, dtype=np.float64) - low)
    y = g.op("Mul", g.op("Add", g.op("Tanh", x), g.const(1.0)), g.const(half))
    return g.op("Add", g.const(low), y, out=out)


def _onnx_heading(g: _Graph, u: str, out: str) -> str:
    """:func:`dirl_cli.algos.nets.heading` as ONNX nodes (atan2 of x >= 0 via Atan)."""
    col = [g.const(np.array([0]), np.int64), g.const(np.array([1]), np.int64)]
    u0, u1 = (g.op("Gather", u, c, axis=1) for c in col)  # (n, 1) each
    r = g.op("Sqrt", g.op("Add", g.op("Mul", u0, u0), g.op("Mul", u1, u1)))
    k = g.op("Div", g.const(1.0), g.op("Max", r, g.const(1.0)))
    c0, c1 = g.op("Mul", u0, k), g.op("Mul", u1, k)
    neg = g.op("Less", c0, g.const(0.0))
    s = g.op("Where", neg, g.const(-1.0), g.const(1.0))
    x, y = g.op("Mul", s, c0), g.op("Mul", s, c1)
    ratio = g.op("Div", y, g.op("Max", x, g.const(1e-30)))
    side = g.op("Mul", g.op("Sign", y), g.const(np.pi / 2))
    theta = g.op("Where", g.op("Greater", x, g.const(0.0)), g.op("Atan", ratio), side)
    v = g.op("Mul", s, g.op("Min", r, g.const(1.0)))
    a1 = g.op("Mul", theta, g.const(2.0 / np.pi))
    return g.op("Concat", v, a1, axis=1, out=out)


_ONNX_OPS = {
    "add": "Add",
    "sub": "Sub",
    "mul": "Mul",
    "min": "Min",
    "max": "Max",
    "neg": "Neg",
    "abs": "Abs",
    "sqrt": "Sqrt",
}


def _onnx_program(g: _Graph, expr: Expr, obs: str, out: str | None = None) -> str:
    """The ONNX interpreter of a program: one node per linearised step (constants are scalars
    that broadcast; a program that reads no coordinate is spread over the batch)."""
    names: list[str] = []
    for st in linearize(expr):
        if st.op == "obs":
            v = g.op("Gather", obs, g.const(np.array(int(st.value)), np.int64), axis=1)
        elif st.op == "const":
            v = g.const(st.value)
        elif st.op == "if_positive":
            c, a, b = (names[i] for i in st.args)
            v = g.op("Where", g.op("Greater", c, g.const(0.0)), a, b)
        else:
            v = g.op(_ONNX_OPS[st.op], *(names[i] for i in st.args))
        names.append(v)
    shape = g.op("Shape", obs, end=1)
    if not obs_dims(expr):
        return g.op("Expand", names[-1], shape, out=out)
    return g.op("Identity", names[-1], out=out)


def _onnx_model(build: Callable[[_Graph], None], obs_dim: int, out_shape: list[Any], doc: str):
    onnx, TensorProto, helper, numpy_helper = onnx_modules()
    g = _Graph(helper, numpy_helper)
    build(g)
    graph = helper.make_graph(
        g.nodes,
        "dirl",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", obs_dim])],
        [helper.make_tensor_value_info(out_shape[0], TensorProto.FLOAT, ["batch", *out_shape[1:]])],
        initializer=g.inits,
    )
    model = helper.make_model(
        graph,
        opset_imports=[helper.make_opsetid("", ONNX_OPSET)],
        producer_name="dirl",
        doc_string=doc,
    )
    model.ir_version = ONNX_IR_VERSION
    onnx.checker.check_model(model)
    return model


def _run_onnx(files: dict[str, bytes], ep: ExportedPath, obs: np.ndarray) -> dict[str, Any]:
    """Largest gaps of the ONNX models (onnxruntime, when installed) to dirl's numpy functions."""
    try:
        import onnxruntime as ort
    except ImportError:
        return {}
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1

    def run(name: str) -> np.ndarray:
        sess = ort.InferenceSession(files[name], opts, providers=["CPUExecutionProvider"])
        return sess.run(None, {"obs": obs.astype(np.float32)})[0].astype(np.float64)

    act_err, val_err = 0.0, 0.0
    for k, (pol, node) in enumerate(zip(ep.run.policies, ep.programs, strict=True)):
        act_err = max(act_err, float(np.abs(run(f"edge-{k}.onnx") - pol.act(obs)).max()))
        if node is not None:
            want = compile_numpy(node)(obs)
            finite = np.isfinite(want)
            gap = np.abs(run(f"target-{k}.onnx")[finite] - want[finite])
            val_err = max(val_err, float(gap.max(initial=0.0)))
    return {"onnxruntime_max_action_error": act_err, "onnxruntime_max_target_error": val_err}


def export_onnx(run: Any, out_dir: Path, *, verify: int = 32, seed: int = 0) -> dict[str, Any]:
    """Write ``edge-<k>.onnx``, ``target-<k>.onnx`` and ``manifest.json``; returns the manifest."""
    onnx_modules()
    ep = prepare(run)
    sim = run.bound.sim
    obs_dim, act_dim = int(sim.obs_dim), int(sim.act_dim)
    manifest = common_manifest(ep, "onnx")
    files: dict[str, bytes] = {}
    stages = []
    for k, (st, pol, node) in enumerate(zip(ep.stages, run.policies, ep.programs, strict=True)):
        name = f"edge-{k}.onnx"
        model = _onnx_model(
            lambda g, p=pol: _onnx_policy(g, p, "obs", "action"),
            obs_dim,
            ["action", act_dim],
            f"dirl edge policy {st['edge']} (stage {k})",
        )
        files[name] = model.SerializeToString()
        st = {**st, "policy": name, "target_model": None}
        if node is not None:
            tname = f"target-{k}.onnx"
            model = _onnx_model(
                lambda g, q=node: _onnx_program(g, q, "obs", "value"),
                obs_dim,
                ["value"],
                f"dirl target of stage {k}: {st['target']} (holds when > 0)",
            )
            files[tname] = model.SerializeToString()
            st["target_model"] = tname
        else:
            st["target_unsupported"] = str(ep.unsupported[k])
        stages.append(st)
    manifest["stages"] = stages
    manifest["onnx"] = {
        "opset": ONNX_OPSET,
        "policy": {
            "inputs": {"obs": ["batch", obs_dim]},
            "outputs": {"action": ["batch", act_dim]},
        },
        "target": {"inputs": {"obs": ["batch", obs_dim]}, "outputs": {"value": ["batch"]}},
        "dtype": "float32",
    }
    if verify > 0:
        traj, _, _, _ = sample_rollouts(run, verify, seed)
        obs = traj.reshape(-1, obs_dim)
        check_programs(ep, obs)
        manifest["verified"] = {
            "programs_checked_on": len(obs),
            "seed": seed,
            **_run_onnx(files, ep, obs),
        }
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        ck.atomic_write_bytes(out_dir / name, data)
    ck.write_json(out_dir / MANIFEST_FILE, manifest)
    return manifest
