"""``dirl export``: the exported files reproduce dirl's path policy without dirl.

A tiny rooms run is trained once. Its evaluation (the same code and seed as ``dirl eval``)
is recorded: start states, trajectories, stages and dirl's own actions. Each export is then
loaded in a fresh ``python -c`` that can only import torch / onnxruntime / numpy (importing
``dirl_cli`` there raises), driven along the recorded trajectories step by step, and must
give the same stages, the same actions (up to float tolerance) and so the same success rate.
"""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.errors import DirlError

torch = pytest.importorskip("torch")

ROOT = Path(__file__).resolve().parents[1]
EVAL_EPISODES = 300

# reach-only sequencing: a rollout satisfies the spec exactly when it completes the path, so
# the subprocess can compute the success rate from its own stages.
TASK = """\
env: {env}
spec: reach(1, 0); reach(0, 0)
train:
  episodes_per_edge: 6000   # ARS stops early once an edge is solved
  estimate_episodes: 200
eval:
  episodes: {episodes}
  horizon: 60
seed: 3
"""

# Runs without dirl: sys.modules["dirl_cli"] = None makes any import of it fail.
PRELUDE = """
import sys
sys.modules["dirl_cli"] = None
import json
import numpy as np
data = np.load(sys.argv[1])
traj, stages, actions, lengths = data["traj"], data["stages"], data["actions"], data["lengths"]
n, T, d = traj.shape
live = np.arange(T)[None, :] <= lengths[:, None]
"""

TORCHSCRIPT_CHECK = (
    PRELUDE
    + """
import torch
torch.set_num_threads(1)
out = {}
for name, path in zip(sys.argv[2::2], sys.argv[3::2]):
    extra = {"dirl.json": ""}
    policy = torch.jit.load(path, _extra_files=extra)
    meta = json.loads(extra["dirl.json"])
    dtype = torch.float64 if meta["torchscript"]["dtype"] == "float64" else torch.float32
    stage = torch.zeros(n, dtype=torch.long)
    steps = torch.zeros(n, dtype=torch.long)
    got_a, got_s = [], []
    with torch.no_grad():
        for t in range(T):
            a, stage, steps = policy(torch.as_tensor(traj[:, t], dtype=dtype), stage, steps)
            got_a.append(a.double().numpy())
            got_s.append(stage.numpy().copy())
        # one observation, no steps argument: the once-per-step convention
        a1, s1, k1 = policy(torch.as_tensor(traj[0, 0], dtype=dtype), torch.tensor(0))
    got_a, got_s = np.stack(got_a, 1), np.stack(got_s, 1)
    out[name] = {
        "stage_mismatches": int(((got_s != stages) & live).sum()),
        "max_action_error": float(np.abs(got_a - actions)[live].max()),
        "success_rate": float((got_s[:, -1] == policy.num_stages).mean()),
        "single": [list(a1.shape), int(s1), int(s1.dim())],
        "num_stages": int(policy.num_stages),
    }
assert "dirl_cli" not in [m.split(".")[0] for m in sys.modules if sys.modules[m] is not None]
print(json.dumps(out))
"""
)

ONNX_CHECK = (
    PRELUDE
    + """
import onnxruntime as ort
import torch
torch.set_num_threads(1)
folder = sys.argv[2]
man = json.load(open(folder + "/manifest.json"))
opts = ort.SessionOptions()
opts.intra_op_num_threads = 1
sess = lambda f: ort.InferenceSession(folder + "/" + f, opts, providers=["CPUExecutionProvider"])
pols = [sess(s["policy"]) for s in man["stages"]]
tgts = [sess(s["target_model"]) for s in man["stages"]]
K = man["num_stages"]
ts = torch.jit.load(sys.argv[3])
stage = np.zeros(n, dtype=np.int64)
steps = np.zeros(n, dtype=np.int64)
tstage = torch.zeros(n, dtype=torch.long)
got_a, got_s, vs_torch = [], [], 0.0
for t in range(T):
    obs = traj[:, t].astype(np.float32)
    value = np.zeros(n, dtype=np.float32)
    for k in range(K):
        value = np.where(stage == k, tgts[k].run(None, {"obs": obs})[0], value)
    hit = (stage < K) & ((stage == 0) | (steps > 0)) & (value > 0)
    stage = stage + hit
    steps[hit] = 0
    act = np.zeros((n, man["action"]["dim"]), dtype=np.float32)
    for k in range(K):
        act = np.where((stage == k)[:, None], pols[k].run(None, {"obs": obs})[0], act)
    steps += stage < K
    with torch.no_grad():
        ta, tstage, _ = ts(torch.as_tensor(obs), tstage)
    vs_torch = max(vs_torch, float(np.abs(ta.numpy() - act)[live[:, t]].max(initial=0.0)))
    got_a.append(act.astype(np.float64))
    got_s.append(stage.copy())
got_a, got_s = np.stack(got_a, 1), np.stack(got_s, 1)
print(json.dumps({
    "stage_mismatches": int(((got_s != stages) & live).sum()),
    "max_action_error": float(np.abs(got_a - actions)[live].max()),
    "max_error_vs_torchscript": vs_torch,
    "success_rate": float((got_s[:, -1] == K).mean()),
    "imported_dirl": any(m.split(".")[0] == "dirl_cli" for m, v in sys.modules.items() if v),
}))
"""
)


def run_without_dirl(script: str, *args: str, cwd: Path) -> dict:
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A complete two-edge rooms run, its evaluation and dirl's actions along it."""
    from dirl_cli.config import load_task
    from dirl_cli.evaluate import evaluate, load_run
    from dirl_cli.planning.path_policy import PathPolicy
    from dirl_cli.train import train

    tmp = tmp_path_factory.mktemp("export")
    task_file = tmp / "task.yaml"
    task_file.write_text(TASK.format(env=ROOT / "envs" / "rooms9.yaml", episodes=EVAL_EPISODES))
    run_dir = tmp / "run"
    manifest = train(load_task(task_file), run_dir)
    assert manifest.status == "complete" and len(manifest.path_edges) == 2
    run = load_run(run_dir)
    # `dirl eval RUN --horizon H`, with H the median time the path takes: about half the
    # rollouts succeed, so the success rate says something (whatever the learner's quality)
    probe = evaluate(run, EVAL_EPISODES, seed=0, keep=True)
    taken = probe.lengths[probe.extra["satisfied"]]
    horizon = int(np.median(taken)) if len(taken) else probe.horizon
    res = evaluate(run, EVAL_EPISODES, seed=0, horizon=horizon, keep=True)
    targets = [run.bound.pred_fn(run.graph.region(v)) for v in run.path[1:]]
    pp = PathPolicy(run.policies, targets, run.bound.sim.act_dim)
    traj, stages = res.trajectories, res.stages
    actions = np.stack([pp.act(traj[:, t], stages[:, t]) for t in range(traj.shape[1])], axis=1)
    rec = tmp / "eval.npz"
    np.savez(
        rec,
        traj=traj,
        stages=stages,
        actions=actions,
        lengths=res.lengths,
        starts=traj[:, 0],
        satisfied=res.extra["satisfied"],
    )
    completed = stages[:, -1] == len(run.policies)
    assert np.array_equal(
        completed, res.extra["satisfied"]
    )  # why the subprocess can count successes
    assert 0 < res.successes < EVAL_EPISODES, "the tiny run should both succeed and fail sometimes"
    yield {"dir": run_dir, "run": run, "res": res, "rec": rec, "tmp": tmp}
    run.close()


def test_torchscript_reproduces_dirl_eval(trained):
    from dirl_cli.export import export_run

    f32, m32 = export_run(trained["dir"], "torchscript", trained["tmp"] / "ts32")
    f64, _ = export_run(trained["dir"], "torchscript", trained["tmp"] / "ts64", dtype="float64")
    assert m32["verified"]["stage_mismatches"] == 0
    assert sorted(p.name for p in f32.iterdir()) == ["manifest.json", "path_policy.pt"]
    out = run_without_dirl(
        TORCHSCRIPT_CHECK,
        str(trained["rec"]),
        "f32",
        str(f32 / "path_policy.pt"),
        "f64",
        str(f64 / "path_policy.pt"),
        cwd=trained["tmp"],
    )
    res = trained["res"]
    lo, hi = res.ci95
    for name, tol in (("f32", 1e-5), ("f64", 1e-12)):
        got = out[name]
        assert got["num_stages"] == 2
        assert got["stage_mismatches"] == 0, got
        assert got["max_action_error"] < tol, got
        assert got["success_rate"] == pytest.approx(res.rate)
        assert lo <= got["success_rate"] <= hi
        assert got["single"] == [[2], int(trained["res"].stages[0, 0]), 0]


def test_onnx_matches_dirl_and_torchscript(trained):
    pytest.importorskip("onnxruntime")
    from dirl_cli.export import export_run

    ts, _ = export_run(trained["dir"], "torchscript", trained["tmp"] / "ts-for-onnx", verify=0)
    folder, _ = export_run(trained["dir"], "onnx", trained["tmp"] / "onnx")
    names = sorted(p.name for p in folder.iterdir())
    assert names == [
        "edge-0.onnx",
        "edge-1.onnx",
        "manifest.json",
        "target-0.onnx",
        "target-1.onnx",
    ]
    on_disk = json.loads((folder / "manifest.json").read_text())
    assert on_disk["num_stages"] == 2 and on_disk["start_mode"] == "restore"
    assert [s["target"] for s in on_disk["stages"]] == ["reach(1, 0)", "reach(0, 0)"]
    assert all("safety" in s and s["target_program"] for s in on_disk["stages"])
    assert on_disk["observation"] == {"dim": 2, "names": ["s0", "s1"]}
    assert on_disk["action"]["low"] == [-1.0, -1.0] and on_disk["action"]["high"] == [1.0, 1.0]
    out = run_without_dirl(
        ONNX_CHECK, str(trained["rec"]), str(folder), str(ts / "path_policy.pt"), cwd=trained["tmp"]
    )
    assert not out["imported_dirl"]
    assert out["stage_mismatches"] == 0, out
    assert out["max_action_error"] < 1e-5, out
    assert out["max_error_vs_torchscript"] < 1e-5, out
    assert out["success_rate"] == pytest.approx(trained["res"].rate)


def test_unsupported_atom_names_it_and_onnx_still_exports(trained, monkeypatch):
    from dirl_cli import export as E
    from dirl_cli.export import programs

    monkeypatch.setattr(programs, "program_of", lambda fn, obs_dim, where: None)
    with pytest.raises(DirlError, match=r"`reach\(1, 0\)`.*--format onnx"):
        E.export_run(trained["dir"], "torchscript", trained["tmp"] / "nope", verify=0)
    if pytest.importorskip("onnx"):
        folder, man = E.export_run(
            trained["dir"], "onnx", trained["tmp"] / "onnx-partial", verify=0
        )
        assert [s["target_model"] for s in man["stages"]] == [None, None]
        assert "reach(1, 0)" in man["stages"][0]["target_unsupported"]
        assert sorted(p.name for p in folder.iterdir()) == [
            "edge-0.onnx",
            "edge-1.onnx",
            "manifest.json",
        ]


def test_cli(trained, capsys):
    from dirl_cli.cli import app

    out = trained["tmp"] / "cli"
    app(["export", str(trained["dir"]), "-o", str(out), "--verify", "4"], standalone_mode=False)
    text = capsys.readouterr().out
    assert "torchscript export of path u0 -> u1 -> u2" in text and "0 stage mismatches" in text
    assert (out / "path_policy.pt").is_file()
    for args, msg in (
        (["--format", "tflite"], "--format must be `torchscript` or `onnx`"),
        (["--dtype", "half"], "--dtype must be one of float32, float64"),
        (["--format", "onnx", "--dtype", "float64"], "ONNX models are float32"),
    ):
        if "onnx" in args and importlib.util.find_spec("onnx") is None:
            continue  # the `onnx` extra is not installed: that check comes after it
        with pytest.raises(SystemExit) as e:
            app(["export", str(trained["dir"]), "-o", str(out), *args])
        assert e.value.code == 1  # usage errors exit 1, as every bad input
        assert msg in capsys.readouterr().err


def test_cli_incomplete_run(tmp_path, capsys):
    from dirl_cli.cli import app

    with pytest.raises(SystemExit) as e:
        app(["export", str(tmp_path)])
    assert e.value.code == 1 and "manifest.json" in capsys.readouterr().err


# ------------------------------------------------------------------ the predicate compiler


def _random_obs(rng, n, d, scale):
    return rng.uniform(-scale, scale, size=(n, d))


def _check_all_backends(program, fn, obs):
    """numpy program, torch module and ONNX model against the bound numpy predicate."""
    from dirl_cli.export import onnx as O
    from dirl_cli.export.torchscript import script, torch_program
    from dirl_cli.predicates.program import compile_numpy, from_json, to_json

    node = from_json(program, obs.shape[1])
    want = fn(obs)
    np.testing.assert_allclose(compile_numpy(node)(obs), want, rtol=1e-12, atol=1e-12)
    back = from_json(json.loads(json.dumps(to_json(node))), obs.shape[1])  # the manifest form
    np.testing.assert_allclose(compile_numpy(back)(obs), want, rtol=1e-12, atol=1e-12)
    mod = script(torch_program(node))
    got = mod(torch.as_tensor(obs)).numpy()
    assert got.shape == want.shape
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    if pytest.importorskip("onnxruntime"):
        import onnxruntime as ort

        model = O._onnx_model(
            lambda g: O._onnx_program(g, node, "obs", "value"), obs.shape[1], ["value"], "t"
        )
        sess = ort.InferenceSession(model.SerializeToString(), providers=["CPUExecutionProvider"])
        got = sess.run(None, {"obs": obs.astype(np.float32)})[0]
        assert got.shape == want.shape
        finite = np.isfinite(want)
        np.testing.assert_allclose(got[finite], want[finite], rtol=1e-4, atol=1e-4)
        assert np.array_equal(got[~finite], want[~finite])


def test_rooms_programs_with_connectives():
    from dirl_cli.config import load_env_file
    from dirl_cli.envs.rooms.predicates import REGISTRY
    from dirl_cli.export.programs import pred_program
    from dirl_cli.predicates.bind import bind_atoms, compile_pred
    from dirl_cli.spec.parser import parse_predicate

    env = load_env_file(ROOT / "envs" / "rooms9.yaml")
    rng = np.random.default_rng(0)
    obs = np.concatenate([_random_obs(rng, 400, 2, 30) + 15, rng.uniform(3, 5, (50, 2))])
    for text in (
        "reach(2, 0)",
        "avoid(1, 0)",
        "reach(0, 1) & !reach(1, 1) | avoid(2, 2)",
        "true",
        "false",
        "reach(1, 2) & true",
    ):
        pred = parse_predicate(text)
        fns = bind_atoms(pred, REGISTRY, env)
        _check_all_backends(pred_program(pred, fns, 2, "rooms"), compile_pred(pred, fns), obs)


def test_fetch_programs():
    from dirl_cli.envdefs import FetchEnvDef
    from dirl_cli.export.programs import pred_program
    from dirl_cli.predicates.bind import bind_atoms, compile_pred
    from dirl_cli.predicates.fetch import REGISTRY
    from dirl_cli.spec.parser import parse_predicate

    env = FetchEnvDef(goals={"corner1": (1.15, 1.0, 0.425)}, goal_eps={"corner1": 0.01})
    rng = np.random.default_rng(1)
    obs = rng.uniform(0.0, 1.5, size=(300, 31))
    for text in (
        "NearObj",
        "HoldingObj",
        "LiftedObj",
        "ObjAt(goal)",
        "ObjAt(corner1)",
        "ObjAt([1.2, 1.0, 0.5])",
    ):
        pred = parse_predicate(text)
        fns = bind_atoms(pred, REGISTRY, env)
        _check_all_backends(pred_program(pred, fns, 31, "fetch"), compile_pred(pred, fns), obs)


def test_primitive_method_and_malformed_programs():
    from dirl_cli.export.programs import UnsupportedAtom, atom_program
    from dirl_cli.predicates.program import compile_numpy, from_json
    from dirl_cli.spec.ast import Atom

    class Disc:  # the older user form: a numpy function plus a `primitive()` dict
        def __call__(self, obs):
            return 0.5 - np.linalg.norm(obs[:, :2] - [1.0, 2.0], axis=1)

        def primitive(self):
            return {"ball": {"dims": [0, 1], "center": [1.0, 2.0], "radius": 0.5}}

    class Box:
        def __call__(self, obs):
            m = np.minimum(obs[:, [2, 0]] - [0.0, -1.0], [1.0, 0.5] - obs[:, [2, 0]])
            inner = m.min(axis=1)
            return np.where(inner > 0.0, inner, np.minimum(m, 0.0).sum(axis=1))

        def primitive(self):
            return {"box": {"dims": [2, 0], "low": [0.0, -1.0], "high": [1.0, 0.5]}}

    class Mixed:  # dense ball rows and an affine form
        def __call__(self, obs):
            y = obs @ np.array([[1.0, -1.0, 0.0], [0.0, 0.0, 2.0]]).T + [0.5, 0.0]
            return np.maximum(0.3 - np.sqrt((y * y).sum(axis=1)), 2 * obs[:, 2] - obs[:, 0] + 0.5)

        def primitive(self):
            ball = {
                "ball": {"A": [[1.0, -1.0, 0.0], [0.0, 0.0, 2.0]], "b": [0.5, 0.0], "radius": 0.3}
            }
            aff = {"affine": {"dims": [2, 0], "weights": [2.0, -1.0], "bias": 0.5}}
            return {"max": [ball, aff]}

    obs = np.random.default_rng(2).normal(size=(100, 3))
    for fn in (Disc(), Box(), Mixed()):
        _check_all_backends(atom_program(Atom("near"), fn, 3, "gymnasium"), fn, obs)
    with pytest.raises(UnsupportedAtom, match="`far` has no primitive form"):
        atom_program(Atom("far"), lambda o: o[:, 0], 3, "gymnasium")
    for bad, msg in (
        ({"ball": {"dims": [5], "center": [0.0], "radius": 1}}, "outside 0..2"),
        ({"cube": {}}, "unknown form `cube`"),
        ({"box": {"dims": [0], "low": [0, 1], "high": [1]}}, "list of 1 numbers"),
        ({"min": []}, "non-empty list"),
        ({"obs": 3}, "outside 0..2"),
        ({"obs": 1.5}, "must be an integer"),
        ({"sub": [{"obs": 0}]}, "takes 2 programs"),
        ({"const": "x"}, "takes a number"),
    ):
        with pytest.raises(DirlError, match=msg):
            from_json(bad, 3)
    const = from_json({"max": [{"const": 1.5}, {"const": False}]}, 3)
    np.testing.assert_array_equal(compile_numpy(const)(obs), np.full(100, 1.5))


def test_onnx_extra_missing_is_a_clear_error(trained, monkeypatch):
    from dirl_cli.export import export_run

    monkeypatch.setitem(sys.modules, "onnx", None)  # as if the `onnx` extra were not installed
    with pytest.raises(DirlError, match=r'pip install "dirl\[onnx\]"'):
        export_run(trained["dir"], "onnx", trained["tmp"] / "no-onnx")
    assert not (trained["tmp"] / "no-onnx").exists()
