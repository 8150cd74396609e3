"""A gymnasium world in YAML alone (issue 18): observation parts, wrappers by name, MuJoCo
states without user code, declared atoms, world defaults, id hints, the pool of instances.

MuJoCo tests skip where mujoco / gymnasium-robotics are not installed (CI installs the
fetch extra, so they run there); each uses tiny budgets.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from dirl_cli.core.errors import DirlError
from dirl_cli.task.config import load_env_file, load_task
from tests.conftest import cli as run_cli

gym = pytest.importorskip("gymnasium")

from dirl_cli.envs.gymnasium_env import GymnasiumSim, predicate_registry  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def has(*mods: str) -> bool:
    from importlib.util import find_spec

    return all(find_spec(m) is not None for m in mods)


needs_mujoco = pytest.mark.skipif(not has("mujoco"), reason="mujoco is not installed")
needs_robotics = pytest.mark.skipif(
    not has("mujoco", "gymnasium_robotics"), reason="gymnasium-robotics (fetch extra) not installed"
)


def write(tmp: Path, name: str, body: str) -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text(textwrap.dedent(body))
    return p


def cli(capsys, *args) -> tuple[int, str]:
    """``dirl ARGS`` in this process: (exit code, stdout and stderr together)."""
    code, out, err = run_cli(capsys, *args)
    return code, out + err


PENDULUM = """\
kind: gymnasium
env_id: Pendulum-v1
observation:
  - {index: "0:2", names: [c, s]}
  - {index: 2, names: [w]}
wrappers:
  - {name: TimeLimit, max_episode_steps: 5}
  - {name: RescaleAction, min_action: -1.0, max_action: 1.0}
atoms:
  up:
    doc: the pole within 0.5 of upright
    ball: {dims: [c, s], center: [1, 0], radius: 0.5}
  right:
    halfspace: {dims: [s], normal: [-2], offset: 0}
  spin:
    params: [lo, hi]
    box: {dims: [w], low: [lo], high: [hi]}
  still_not_up:
    all: [{not: {ball: {dims: [c, s], center: [1, 0], radius: 0.5}}}, {box: {dims: [2], low: [-1], high: [1]}}]
"""


def test_yaml_world_parts_wrappers_and_atoms(tmp_path):
    env = load_env_file(write(tmp_path, "pend", PENDULUM))
    reg = predicate_registry(env)
    assert reg.names() == ["right", "spin", "still_not_up", "up"]
    sim = GymnasiumSim(env)
    assert (sim.obs_dim, sim.act_dim, sim.obs_names) == (3, 1, ["c", "s", "w"])
    np.testing.assert_array_equal(sim.act_low, [-1.0])  # RescaleAction applied
    assert sim.can_restore is False  # Pendulum has no get_state and no MuJoCo: replay
    sim.reset(sim.initial_states(2, np.random.default_rng(0)))
    for _ in range(7):
        obs = sim.step(np.zeros((2, 1)))
    assert np.all(sim._steps == 5)  # TimeLimit: each copy frozen after 5 steps
    o = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, -3.0]])
    up = reg.get("up").bind((), env)
    np.testing.assert_allclose(up(o), [0.5, 0.5 - np.sqrt(2)])
    right = reg.get("right").bind((), env)  # -s >= 0, a unit-normal distance
    np.testing.assert_allclose(right(o), [0.0, -1.0])
    spin = reg.get("spin").bind((-1.0, 1.0), env)
    assert spin(o)[0] > 0 > spin(o)[1]
    both = reg.get("still_not_up").bind((), env)
    np.testing.assert_allclose(both(o), np.minimum(-up(o), [0.5, -2.0]))
    assert obs.shape == (2, 3)
    sim.close()


def test_declared_atoms_export_as_programs(tmp_path):
    from dirl_cli.predicates.program import Program, to_json

    env = load_env_file(write(tmp_path, "pend", PENDULUM))
    fn = predicate_registry(env).get("spin").bind((0.0, 2.0), env)
    assert isinstance(fn, Program)  # what TorchScript/ONNX export compile
    assert to_json(fn.primitive())


@pytest.mark.parametrize(
    "body, where, message",
    [
        ("observation: [{key: x}]\n", "observation", "has no keys"),
        ("observation: [{index: '0:9'}]\n", "observation", "reaches past the 3 coordinates"),
        ("observation: [{index: 'a-b'}]\n", "observation", "is not a slice"),
        ("wrappers: [{name: TimeLimt}]\n", "wrappers", "did you mean `TimeLimit`"),
        (
            "wrappers: [{name: TransformObservation}]\n",
            "wrappers",
            "not a wrapper an env file can name",
        ),
        (
            "observation: [{names: [a, b, c]}]\natoms: {up: {ball: {dims: [a, q], center: [0, 0], radius: 1}}}\n",
            "atoms",
            "`q` names no observation coordinate",
        ),
        (
            "atoms: {up: {params: [r], ball: {dims: [0], center: [0], radius: rr}}}\n",
            "atoms",
            "neither a number nor a parameter",
        ),
        (
            "atoms: {up: {ball: {dims: [0], center: [0], radius: 1}, box: {}}}\n",
            "atoms",
            "exactly one of",
        ),
        (
            "state: mujoco\natoms: {up: {box: {dims: [0], low: [0], high: [1]}}}\n",
            "state",
            "no MuJoCo",
        ),
    ],
)
def test_yaml_mistakes_are_located(body, where, message, tmp_path, capsys):
    text = "kind: gymnasium\nenv_id: Pendulum-v1\n" + body
    if "atoms" not in body:
        text += "atoms: {up: {box: {dims: [0], low: [0], high: [1]}}}\n"
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    code, out = cli(capsys, "check", p)
    assert code == 1 and message in out, out
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith(where))
    assert f"{p}:{line}:" in out and "Traceback" not in out, out


def test_world_defaults_are_inherited_and_a_task_wins(tmp_path):
    (tmp_path / "envs").mkdir()
    env = (
        PENDULUM
        + "train: {steps_per_edge: 33, ars: {directions: 4, top: 4}}\neval: {episodes: 7}\n"
    )
    write(tmp_path / "envs", "pend", env)
    task = write(tmp_path, "t", "env: pend\nspec: up\n")
    t = load_task(task)
    assert (t.train.steps_per_edge, t.learner.directions, t.eval.episodes) == (33, 4, 7)
    task = write(tmp_path, "t2", "env: pend\nspec: up\ntrain: {steps_per_edge: 9, ars: {top: 2}}\n")
    t = load_task(task)
    assert (t.train.steps_per_edge, t.learner.directions, t.learner.top) == (9, 4, 2)
    write(tmp_path / "envs", "bad", PENDULUM + "train: {steps_per_edge: -1}\n")
    with pytest.raises(DirlError, match=r"bad\.yaml:\d+:\d+: .*steps_per_edge"):
        load_task(write(tmp_path, "t3", "env: bad\nspec: up\n"))


def test_a_yaml_only_world_needs_no_trust_and_a_module_does():
    from dirl_cli.envs.defs import GymnasiumEnvDef
    from dirl_cli.run.integrity import code_it_runs

    atoms = {"up": {"box": {"dims": [0], "low": [0], "high": [1]}}}
    assert code_it_runs(GymnasiumEnvDef(env_id="Pendulum-v1", atoms=atoms)) is None
    assert (
        code_it_runs(GymnasiumEnvDef(env_id="gymnasium_robotics:PointMaze_UMaze-v3", atoms=atoms))
        is None
    )
    assert "imports module `os`" in code_it_runs(GymnasiumEnvDef(env_id="os:system", atoms=atoms))
    assert "gymnasium_robotics" in code_it_runs(
        GymnasiumEnvDef(env_id="gymnasium_robotics:maze_v4", atoms=atoms)
    )
    mod = GymnasiumEnvDef(env_id="Pendulum-v1", predicates="examples.pointmass.predicates")
    assert "predicates module" in code_it_runs(mod)


@needs_robotics
def test_unregistered_id_hints_the_package(tmp_path, capsys):
    import subprocess
    import sys

    p = write(
        tmp_path,
        "maze",
        "kind: gymnasium\nenv_id: PointMaze_UMaze-v3\natoms: {a: {box: {dims: [0], low: [0], high: [1]}}}\n",
    )
    # a fresh process: in this one another test may have imported gymnasium_robotics already
    r = subprocess.run(
        [sys.executable, "-m", "dirl_cli", "check", str(p)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert (
        r.returncode == 1 and "did you mean `gymnasium_robotics:PointMaze_UMaze-v3`" in r.stderr
    ), r.stderr


MUJOCO_ENVS = [
    ("InvertedPendulum-v5", "mujoco"),
    ("Reacher-v5", "mujoco"),
    ("HalfCheetah-v5", "mujoco"),
    ("gymnasium_robotics:PointMaze_UMaze-v3", "gymnasium_robotics"),
    ("gymnasium_robotics:FetchReach-v4", "gymnasium_robotics"),
]


@needs_mujoco
@pytest.mark.parametrize("env_id, needs", MUJOCO_ENVS)
def test_mujoco_states_restore_exactly(env_id, needs, tmp_path):
    if not has(needs):
        pytest.skip(f"{needs} is not installed")
    p = write(
        tmp_path,
        "w",
        f"kind: gymnasium\nenv_id: {env_id}\npool: 3\n"
        "atoms: {a: {box: {dims: [0], low: [0], high: [1]}}}\n",
    )
    sim = GymnasiumSim(load_env_file(p))
    assert sim.state_mode == "mujoco" and sim.can_restore
    rng = np.random.default_rng(1)
    n = 7  # more copies than the pool's 3 instances: copies move on and off them
    sim.reset(sim.initial_states(n, rng))
    acts = rng.uniform(sim.act_low, sim.act_high, size=(12, n, sim.act_dim))
    for a in acts[:4]:
        sim.step(a)
    mid = sim.get_states()
    live = ~sim._ended  # copies that ended (a fallen pendulum) stay frozen until a reset
    first = [sim.step(a) for a in acts[4:]]
    sim.reset(mid)
    again = [sim.step(a) for a in acts[4:]]
    assert live[0]
    for x, y in zip(first, again, strict=True):
        np.testing.assert_array_equal(x[live], y[live])
    assert sim.built == 3
    solo = GymnasiumSim(load_env_file(p))  # each copy alone on its own instance: the same
    solo.reset(mid[:1])
    alone = [solo.step(a[:1]) for a in acts[4:]]
    for x, y in zip(first, alone, strict=True):
        np.testing.assert_array_equal(x[:1], y)
    sim.close()
    solo.close()


def test_mujoco_state_says_why_it_cannot():
    from dirl_cli.envs.mujoco_state import find_physics

    env = gym.make("Pendulum-v1")
    assert "has no MuJoCo `model`/`data`" in find_physics(env.unwrapped)


def test_pool_is_bounded_and_reused(tmp_path):
    """A restorable env builds at most `pool` instances, whatever the batch."""
    from examples.pointmass import PointMassEnv  # noqa: F401 - the checkout's copy

    p = write(
        tmp_path,
        "pm",
        "kind: gymnasium\nenv_id: dirl_cli.examples.pointmass:PointMassEnv\n"
        "predicates: dirl_cli.examples.pointmass.predicates\npool: 4\n",
    )
    sim = GymnasiumSim(load_env_file(p))
    rng = np.random.default_rng(0)
    for n in (3, 50, 200, 10):
        starts = sim.initial_states(n, rng)
        obs = sim.reset(starts)
        np.testing.assert_array_equal(obs, starts)  # the point mass's state is its observation
        a = rng.uniform(-1, 1, size=(n, 2))
        stepped = sim.step(a)
        ref = GymnasiumSim(load_env_file(p))
        ref.reset(starts[:1])
        np.testing.assert_array_equal(stepped[:1], ref.step(a[:1]))
        ref.close()
    assert sim.built == 4
    sim.close()


def _train_eval_export(capsys, task, tmp_path, export_to, verify, *eval_args):
    """`dirl train` the task into tmp_path/run, `dirl eval` it, `dirl export --verify` it:
    each exits 0 (eval prints a success rate)."""
    code, out = cli(capsys, "train", task, "--out", tmp_path / "run", "--quiet")
    assert code == 0, out
    code, out = cli(capsys, "eval", tmp_path / "run", *eval_args)
    assert code == 0 and "success" in out, out
    code, out = cli(capsys, "export", tmp_path / "run", "--output", export_to, "--verify", verify)
    assert code == 0, out


@needs_robotics
def test_pointmaze_yaml_world_trains_a_tiny_task(tmp_path, capsys):
    """The shipped YAML-only PointMaze world: check, a one-edge task, eval, export."""
    pytest.importorskip("torch")
    task = write(
        tmp_path,
        "t",
        "env: pointmaze-umaze\nspec: at(-1, -1)\n"
        "train: {episodes_per_edge: 120, steps_per_edge: 5, estimate_episodes: 20}\n"
        "eval: {episodes: 10}\n",
    )
    _train_eval_export(capsys, task, tmp_path, tmp_path / "p.pt", "5")  # no --trust-code


MOUNTAINCAR = """\
kind: gymnasium
env_id: MountainCar-v0
state: attributes
state_attributes: [state]
observation: [{names: [x, v]}]
atoms:
  right_of: {params: [p], halfspace: {dims: [x], normal: [1], offset: p}}
  left_of: {params: [p], halfspace: {dims: [x], normal: [-1], offset: -p}}
"""


def test_discrete_actions_are_scored_and_argmaxed(tmp_path):
    sim = GymnasiumSim(load_env_file(write(tmp_path, "mc", MOUNTAINCAR)))
    assert sim.discrete and sim.act_dim == 3 and sim.state_mode == "attributes"
    np.testing.assert_array_equal(sim.act_low, -1.0)
    starts = sim.initial_states(4, np.random.default_rng(0))
    sim.reset(starts)
    scores = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0], [0.2, 0.1, 0.9]])
    obs = sim.step(scores)
    env = gym.make("MountainCar-v0").unwrapped
    for i, action in enumerate([0, 2, 1, 2]):
        env.reset()
        env.state = starts[i, :2].copy()
        want, *_ = env.step(action)
        np.testing.assert_allclose(obs[i], want, rtol=1e-6)
    mid = sim.get_states()
    first = [sim.step(scores) for _ in range(5)]
    sim.reset(mid)
    assert all(np.array_equal(a, sim.step(scores)) for a in first)
    sim.close()


def test_a_discrete_task_trains_evaluates_and_exports(tmp_path, capsys):
    pytest.importorskip("torch")
    (tmp_path / "envs").mkdir()
    write(tmp_path / "envs", "mc", MOUNTAINCAR)
    task = write(
        tmp_path,
        "t",
        "env: mc\nspec: right_of(-0.5)\n"
        "train: {episodes_per_edge: 120, steps_per_edge: 30, estimate_episodes: 20}\n"
        "eval: {episodes: 10}\n",
    )
    _train_eval_export(capsys, task, tmp_path, tmp_path / "x", "4", "--fresh")
    import json

    meta = json.loads((tmp_path / "x" / "manifest.json").read_text())
    assert "argmax" in meta["action"]["discrete"]


LIMITED = """
import gymnasium as gym
from dirl_cli.examples.pointmass import PointMassEnv

def make():
    return gym.wrappers.TimeLimit(PointMassEnv(), max_episode_steps=3)
"""


def test_a_factorys_time_limit_is_switched_off(tmp_path, monkeypatch):
    """Shared instances would count every copy's steps: an env's own TimeLimit is off."""
    (tmp_path / "limited_mod.py").write_text(LIMITED)
    monkeypatch.syspath_prepend(str(tmp_path))
    p = write(
        tmp_path,
        "lim",
        "kind: gymnasium\nenv_id: limited_mod:make\n"
        "predicates: dirl_cli.examples.pointmass.predicates\npool: 2\n",
    )
    sim = GymnasiumSim(load_env_file(p))
    sim.reset(sim.initial_states(5, np.random.default_rng(0)))
    for _ in range(10):
        sim.step(np.full((5, 2), 0.1))
    assert not sim._ended.any() and np.all(sim._steps == 10)
    sim.close()


@needs_robotics
def test_a_run_trained_in_replay_mode_reopens_in_replay_mode(tmp_path, capsys):
    """A MuJoCo env trained in replay mode (as dirl did before it restored MuJoCo states)
    keeps replay rows: it is reopened in replay mode, not with MuJoCo states."""
    import hashlib
    import json

    pytest.importorskip("torch")
    (tmp_path / "envs").mkdir()
    env = (ROOT / "envs" / "pointmaze-umaze.yaml").read_text()
    write(tmp_path / "envs", "maze", env.replace("name: pointmaze-umaze\n", "state: replay\n"))
    task = write(
        tmp_path,
        "t",
        "env: maze\nspec: at(-1, -1)\n"  # replay mode builds an instance per copy: few copies
        "train: {episodes_per_edge: 8, steps_per_edge: 5, estimate_episodes: 10,"
        " ars: {directions: 2, top: 1, check_episodes: 10}}\n"
        "eval: {episodes: 10}\n",
    )
    code, out = cli(capsys, "train", task, "--out", tmp_path / "run", "--quiet")
    assert code == 0, out
    run = tmp_path / "run"
    m = json.loads((run / "manifest.json").read_text())
    assert m["start_mode"] == "replay"
    text = (run / "env.yaml").read_text().replace("state: replay\n", "")
    (run / "env.yaml").write_text(text)  # what such a run's env file said: no `state:`
    m["env"]["state"] = "auto"
    m["env_sha256"] = hashlib.sha256((run / "env.yaml").read_bytes()).hexdigest()
    (run / "manifest.json").write_text(json.dumps(m))
    code, out = cli(capsys, "eval", run, "--fresh")
    assert code == 0 and "success" in out, out
