"""Predicate programs: the numpy interpreter gives *bitwise* the values of the hand-written
numpy predicates the built-ins had before they became programs (training results are pinned
on those values), and the three interpreters of a program agree."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dirl_cli.config import load_env_file
from dirl_cli.envdefs import FetchEnvDef
from dirl_cli.envs.rooms import predicates as R
from dirl_cli.predicates import fetch as F
from dirl_cli.predicates.bind import bind_atoms
from dirl_cli.predicates.program import (
    OPS,
    Program,
    compile_numpy,
    from_json,
    if_positive,
    linearize,
    maximum,
    minimum,
    obs,
    sqrt,
    to_json,
)
from dirl_cli.spec.parser import parse_predicate

ROOT = Path(__file__).resolve().parents[2]

# ---- the previous hand-written numpy predicates, kept verbatim as references


def ref_centre_box(low, high, sign, o):
    o = np.asarray(o, dtype=np.float64)
    s0, s1 = o[..., 0], o[..., 1]
    m0 = np.minimum(s0 - float(low[0]), float(high[0]) - s0)
    m1 = np.minimum(s1 - float(low[1]), float(high[1]) - s1)
    inner = np.minimum(m0, m1)
    outer = np.minimum(m0, 0.0) + np.minimum(m1, 0.0)
    value = np.where(inner > 0.0, inner, outer)
    return value if sign > 0 else -value


def _width(o):
    return o[..., 9] + o[..., 10]


def _norm(diff, extra):
    return np.sqrt(np.sum(diff * diff, axis=-1) + extra * extra)


def ref_fetch(name, arg, envdef, o):
    o = np.asarray(o, dtype=np.float64)
    if name == "NearObj":
        d = o[..., 0:3] - (o[..., 3:6] + np.array([0.0, 0.0, 0.065]))
        return 0.03 - _norm(d, _width(o) - 0.1)
    if name == "HoldingObj":
        return 0.03 - _norm(o[..., 0:3] - o[..., 3:6], _width(o) - 0.045)
    if name == "LiftedObj":
        return o[..., 5] - 0.45
    if arg == "goal":
        return 0.05 - _norm(o[..., 25:28] - o[..., 3:6], _width(o) - 0.045)
    if isinstance(arg, str):
        point, eps = np.asarray(envdef.goals[arg]), envdef.goal_eps.get(arg, 0.05)
    else:
        point, eps = np.asarray(arg, dtype=np.float64), 0.05
    d = o[..., 3:6] - point
    return eps - np.sqrt(np.sum(d * d, axis=-1))


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("text", ["reach(2, 0)", "avoid(1, 0)", "reach(0, 1)", "avoid(2, 2)"])
def test_rooms_programs_are_bitwise_the_old_predicates(text):
    env = load_env_file(ROOT / "envs" / "rooms9.yaml")
    atom = parse_predicate(text)
    fn = bind_atoms(atom, R.REGISTRY, env)[atom]
    assert isinstance(fn, Program)
    rng = np.random.default_rng(0)
    low, high = env.centre_box(atom.args)
    o = np.concatenate(
        [
            rng.uniform(-20, 50, (4000, 2)),
            rng.uniform(low[0] - 1, high[0] + 1, (2000, 2)),
            [[low[0], low[1]], [high[0], 4.0], [-0.0, 0.0], [low[0], high[1]]],  # boundaries
        ]
    )
    sign = 1.0 if atom.name == "reach" else -1.0
    assert _same_bits(fn(o), ref_centre_box(low, high, sign, o))
    assert _same_bits(fn(o[7]), ref_centre_box(low, high, sign, o[7]))  # one observation
    assert _same_bits(fn(o[:5].tolist()), ref_centre_box(low, high, sign, o[:5]))


@pytest.mark.parametrize(
    "text",
    [
        "NearObj",
        "HoldingObj",
        "LiftedObj",
        "ObjAt(goal)",
        "ObjAt(corner1)",
        "ObjAt([1.2, 1.0, 0.5])",
    ],
)
def test_fetch_programs_are_bitwise_the_old_predicates(text):
    env = FetchEnvDef(goals={"corner1": (1.15, 1.0, 0.425)}, goal_eps={"corner1": 0.01})
    atom = parse_predicate(text)
    fn = bind_atoms(atom, F.REGISTRY, env)[atom]
    assert isinstance(fn, Program)
    rng = np.random.default_rng(1)
    o = rng.uniform(-0.5, 1.5, (3000, 31))
    arg = atom.args[0] if atom.args else None
    arg = list(arg) if isinstance(arg, tuple) else arg
    assert _same_bits(fn(o), ref_fetch(atom.name, arg, env, o))
    assert _same_bits(fn(o[3]), ref_fetch(atom.name, arg, env, o[3]))


def test_every_operation_in_three_interpreters():
    torch = pytest.importorskip("torch")
    from dirl_cli.export.torchscript import OPCODES, script, torch_program

    assert set(OPCODES) == set(OPS)
    x, y, z = obs(0), obs(1), obs(2)
    m = minimum(x - 0.5, 2.0 - y)
    e = maximum(if_positive(m, m * 3.0, abs(z) + (-x)), sqrt(abs(y * z)) - 1.0)
    assert {s.op for s in linearize(e)} == set(OPS)
    assert sum(s.op == "min" for s in linearize(e)) == 1  # `m` is computed once
    o = np.random.default_rng(3).normal(size=(500, 3)) * 2
    want = np.maximum(
        np.where(
            (mm := np.minimum(o[:, 0] - 0.5, 2.0 - o[:, 1])) > 0.0,
            mm * 3.0,
            np.abs(o[:, 2]) - o[:, 0],
        ),
        np.sqrt(np.abs(o[:, 1] * o[:, 2])) - 1.0,
    )
    assert _same_bits(compile_numpy(e)(o), want)
    assert _same_bits(compile_numpy(from_json(to_json(e), 3))(o), want)
    got = script(torch_program(e))(torch.as_tensor(o)).numpy()
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=0)
    ort = pytest.importorskip("onnxruntime")
    from dirl_cli.export import onnx as O

    model = O._onnx_model(lambda g: O._onnx_program(g, e, "obs", "value"), 3, ["value"], "t")
    sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
    got = sess.run(None, {"obs": o.astype(np.float32)})[0]
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)


def test_programs_pickle_and_keep_their_values():
    import pickle

    env = load_env_file(ROOT / "envs" / "rooms9.yaml")
    atom = parse_predicate("avoid(1, 2)")
    fn = bind_atoms(atom, R.REGISTRY, env)[atom]
    back = pickle.loads(pickle.dumps(fn))
    o = np.random.default_rng(4).uniform(0, 30, (500, 2))
    assert type(back) is type(fn) and _same_bits(back(o), fn(o)) and back.label == fn.label
    assert len(linearize(back.expr)) == len(linearize(fn.expr))  # shared subtrees stay shared


def test_programs_reject_non_numbers():
    with pytest.raises(TypeError, match="numbers and expressions"):
        obs(0) + "1"
    with pytest.raises(TypeError, match="numbers and expressions"):
        minimum(obs(0), True)
