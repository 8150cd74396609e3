"""`kind: gymnasium` environments: GymnasiumSim, `dirl check`, and the point-mass example end
to end, in restore mode and in replay mode (no state restoring)."""

from __future__ import annotations

import json
import textwrap
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("gymnasium")

from dirl_cli.cli import app
from dirl_cli.core.errors import ConfigError, DirlError
from dirl_cli.envs.base import VecSim
from dirl_cli.envs.gymnasium_env import GymnasiumSim, check_envdef, predicate_registry
from dirl_cli.files.yamlio import load_yaml
from dirl_cli.task.config import load_env_file

ROOT = Path(__file__).resolve().parents[2]
POINTMASS = ROOT / "envs" / "pointmass.yaml"


@pytest.fixture(autouse=True)
def _repo_root(monkeypatch):
    """dirl imports `examples.pointmass` from the current directory, as the docs say."""
    monkeypatch.chdir(ROOT)


def env_file(tmp: Path, name: str, body: str) -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text(textwrap.dedent(body))
    return p


def pointmass_env(tmp: Path, name: str = "pm", **kwargs) -> Path:
    """envs/pointmass.yaml with extra kwargs (e.g. ``restorable=False``)."""
    lines = POINTMASS.read_text().splitlines(keepends=True)
    at = lines.index("kwargs:\n") + 1
    lines[at:at] = [f"  {k}: {json.dumps(v)}\n" for k, v in kwargs.items()]
    p = tmp / f"{name}.yaml"
    p.write_text("".join(lines).replace("name: pointmass\n", f"name: {name}\n"))
    return p


# ------------------------------------------------------------------ the simulator


def test_pointmass_sim_contract_and_exact_restore():
    sim = GymnasiumSim(load_env_file(POINTMASS))
    assert isinstance(sim, VecSim) and sim.can_restore and sim.start_mode == "restore"
    assert (sim.obs_dim, sim.act_dim, sim.state_dim) == (4, 2, 4)
    assert sim.obs_names == ["x", "y", "vx", "vy"]
    np.testing.assert_array_equal(sim.act_low, [-1, -1])
    s0 = sim.initial_states(6, np.random.default_rng(0))
    np.testing.assert_array_equal(s0, sim.initial_states(6, np.random.default_rng(0)))
    assert np.all(np.abs(s0[:, :2]) <= 0.5) and np.all(s0[:, 2:] == 0)
    obs = sim.reset(s0)
    np.testing.assert_array_equal(obs, s0)
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1.5, 1.5, size=(10, 6, 2))  # out of bounds on purpose: the sim clips
    for a in acts[:5]:
        sim.step(a)
    mid = sim.get_states()
    for a in acts[5:]:
        end = sim.step(a)
    sim.reset(mid)
    for a in acts[5:]:
        again = sim.step(a)
    np.testing.assert_array_equal(again, end)
    # the same as stepping the gymnasium env directly
    from examples.pointmass import PointMassEnv

    env = PointMassEnv(size=5.0)
    env.reset(seed=0)
    env.set_state(s0[2])
    for a in acts[:, 2]:
        direct, *_ = env.step(np.clip(a, -1, 1))
    sim.reset(s0)
    for a in acts:
        via_sim = sim.step(a)
    np.testing.assert_allclose(via_sim[2], direct, atol=1e-6)  # float32 actions in the sim
    # inactive copies keep their state
    before = sim.get_states()
    after = sim.step(np.ones((6, 2)), active=np.array([True, False] * 3))
    np.testing.assert_array_equal(after[1::2], before[1::2])
    assert not np.array_equal(after[0::2], before[0::2])
    sim.close()


def test_replay_mode_states_are_seed_rows(tmp_path):
    env = load_env_file(pointmass_env(tmp_path, restorable=False))
    sim = GymnasiumSim(env)
    assert not sim.can_restore and sim.start_mode == "replay" and sim.state_dim == 6
    forced = GymnasiumSim(load_env_file(POINTMASS), restore=False)
    assert not forced.can_restore
    with pytest.raises(ConfigError, match="cannot save and restore"):
        GymnasiumSim(env, restore=True)
    starts = sim.initial_states(4, np.random.default_rng(0))
    assert np.all(starts[:, 1] == 0) and np.all(starts[:, 0] == np.floor(starts[:, 0]))
    obs = sim.reset(starts)
    np.testing.assert_array_equal(obs, starts[:, 2:])
    for _ in range(3):
        sim.step(np.full((4, 2), 0.7))
    rows = sim.get_states()
    np.testing.assert_array_equal(rows[:, :2], np.c_[starts[:, 0], np.full(4, 3.0)])
    with pytest.raises(ValueError, match="takes fresh start rows only"):
        sim.reset(rows)
    again = sim.reset(sim.origins(rows))  # the same seeds: the same starts
    np.testing.assert_array_equal(again, obs)
    sim.close()
    forced.close()


TERMINATING = '''
import gymnasium as gym
import numpy as np

class Stopper(gym.Env):
    """Walks along x and terminates at x >= 3; has no get_state."""
    observation_space = gym.spaces.Box(-10.0, 10.0, shape=(1,))
    action_space = gym.spaces.Box(-1.0, 1.0, shape=(1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = float(self.np_random.uniform(0, 0.5))
        return np.array([self.x]), {}

    def step(self, action):
        self.x += float(action[0])
        return np.array([self.x]), 0.0, self.x >= 3, False, {}

class DictObs(Stopper):
    observation_space = gym.spaces.Dict({"x": gym.spaces.Box(-1.0, 1.0)})

from dirl_cli.predicates import PredicateRegistry
REGISTRY = PredicateRegistry("stopper")
'''


def test_terminated_copies_freeze_and_no_state_functions(tmp_path, monkeypatch):
    (tmp_path / "stopper_mod.py").write_text(TERMINATING)
    monkeypatch.syspath_prepend(str(tmp_path))
    sim = GymnasiumSim(
        load_env_file(
            env_file(
                tmp_path,
                "stop",
                """\
        kind: gymnasium
        env_id: stopper_mod:Stopper
        predicates: stopper_mod
        """,
            )
        )
    )
    assert not sim.can_restore
    sim.reset(sim.initial_states(2, np.random.default_rng(0)))
    for _ in range(6):
        obs = sim.step(np.array([[1.0], [0.1]]))
    assert 3.0 <= obs[0, 0] < 4.0  # stopped where it terminated
    assert obs[1, 0] == pytest.approx(sim.get_states()[1, 2]) and obs[1, 0] < 1.2


def test_registered_id_has_no_time_limit():
    from dirl_cli.envs.defs import GymnasiumEnvDef

    defn = GymnasiumEnvDef(
        env_id="MountainCarContinuous-v0", predicates="examples.pointmass.predicates"
    )
    sim = GymnasiumSim(defn)
    assert (sim.obs_dim, sim.act_dim, sim.can_restore) == (2, 1, False)
    sim.reset(sim.initial_states(1, np.random.default_rng(0)))
    for _ in range(1001):  # its registered TimeLimit is 999 steps
        sim.step(np.zeros((1, 1)))
    assert not sim._ended[0]
    sim.close()


# ------------------------------------------------------------------ dirl check


BAD = {
    "no-module": (
        "env_id: examples.pointmass:PointMassEnv\npredicates: examples.pointmas.predicates\n",
        "predicates",
        "cannot import module `examples.pointmas.predicates`",
    ),
    "no-registry": (
        "env_id: examples.pointmass:PointMassEnv\npredicates: examples.pointmass\n",
        "predicates",
        "must define REGISTRY",
    ),
    "unknown-id": (
        "env_id: MountainCarContinous-v0\npredicates: examples.pointmass.predicates\n",
        "env_id",
        "did you mean `MountainCarContinuous-v0`?",
    ),
    "unknown-class": (
        "env_id: examples.pointmass:PointMasEnv\npredicates: examples.pointmass.predicates\n",
        "env_id",
        "did you mean `PointMassEnv`?",
    ),
    "bad-kwargs": (
        "env_id: examples.pointmass:PointMassEnv\nkwargs: {friction: 2}\n"
        "predicates: examples.pointmass.predicates\n",
        "env_id",
        "friction must be in (0, 1]",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_check_errors_name_file_key_and_suggest(case, tmp_path, capsys):
    body, key, msg = BAD[case]
    path = env_file(tmp_path, case, "kind: gymnasium\n" + body)
    # located: file:line:col at the key, with a caret
    with pytest.raises(ConfigError) as e:
        check_envdef(load_env_file(path), load_yaml(path))
    text = str(e.value)
    assert msg in text and f"{path}:" in text and "^" in text
    line = next(i for i, ln in enumerate(path.read_text().splitlines(), 1) if ln.startswith(key))
    assert e.value.line == line
    # `dirl check` points at the file, line and key, with a caret
    with pytest.raises(SystemExit) as ex:
        app(["check", str(path)])
    err = capsys.readouterr().err
    assert ex.value.code == 1 and msg in err and f"{path}:{line}:" in err and "^" in err
    # and so does `dirl train` of a task on it, before any run directory is made
    task = tmp_path / "task.yaml"
    task.write_text(f"env: {path}\nspec: achieve near(1, 1)\n")
    with pytest.raises(SystemExit) as ex:
        app(["train", str(task), "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert ex.value.code == 1 and msg in err and f"{path}:{line}:" in err and "^" in err, err
    assert "<spec>" not in err and not (tmp_path / "run").exists()


def test_check_dict_observation(tmp_path, monkeypatch):
    (tmp_path / "stopper_mod.py").write_text(TERMINATING)
    monkeypatch.syspath_prepend(str(tmp_path))
    path = env_file(
        tmp_path, "dict", "kind: gymnasium\nenv_id: stopper_mod:DictObs\npredicates: stopper_mod\n"
    )
    sim = GymnasiumSim(load_env_file(path))  # a Dict of Boxes is flattened whole
    assert sim.obs_dim == 1
    sim.close()
    bad = env_file(
        tmp_path,
        "dict2",
        "kind: gymnasium\nenv_id: stopper_mod:DictObs\npredicates: stopper_mod\n"
        "observation: [{key: y}]\n",
    )
    with pytest.raises(DirlError, match=r"has no key `y`.*its keys: x"):
        predicate_registry(load_env_file(bad))


def test_check_ok_lists_predicates(capsys):
    app(
        ["check", str(POINTMASS), str(ROOT / "specs" / "pointmass" / "two-goals.yaml")],
        standalone_mode=False,
    )
    out = capsys.readouterr().out
    assert "near(x: number, y: number)" in out and "away(x: number, y: number, r: number)" in out
    assert "env pointmass (gymnasium), 4 vertices, 4 edges" in out


# ------------------------------------------------------------------ end to end


TASK = """\
env: {env}
spec: ((near(3, 0) or near(0, -3)) ensuring away(1.5, 1.5, 1)); near(3, 3)
train: {{episodes_per_edge: 3000, steps_per_edge: 15, estimate_episodes: 200}}
eval: {{episodes: 200, horizon: 60}}
seed: 1
"""


def _train_and_eval(tmp: Path, name: str, env: Path, capsys) -> tuple[dict, dict]:
    task = tmp / f"{name}.yaml"
    task.write_text(TASK.format(env=env))
    run = tmp / f"run-{name}"
    app(["check", str(task)], standalone_mode=False)
    app(["train", str(task), "--out", str(run), "-q"], standalone_mode=False)
    capsys.readouterr()
    app(["eval", str(run), "--json", "--trust-code"], standalone_mode=False)
    result = json.loads(capsys.readouterr().out)
    return json.loads((run / "manifest.json").read_text()), result


def test_pointmass_end_to_end_restore_and_replay(tmp_path, capsys):
    restore, r_eval = _train_and_eval(tmp_path, "restore", POINTMASS, capsys)
    # the same world with its states replayed (`state: replay`): the same edge random
    # streams (an edge's streams derive from its world, not from how its states are saved)
    env = pointmass_env(tmp_path, "pm-replay")
    env.write_text(env.read_text() + "state: replay\n")
    replay, p_eval = _train_and_eval(tmp_path, "replay", env, capsys)
    assert restore["start_mode"] == "restore" and replay["start_mode"] == "replay"
    assert restore["status"] == replay["status"] == "complete"
    assert r_eval["success_rate"] > 0.5
    # The point mass is deterministic given its reset seed, so replaying the path policy from
    # the seed a stored state came from reaches exactly that state: the same edges learn the
    # same policies, only the replayed steps cost more.
    assert replay["path"] == restore["path"]
    for key, rec in restore["edges"].items():
        other = replay["edges"][key]
        assert other["successes"] == rec["successes"], key
        assert other["train_env_steps"] >= rec["train_env_steps"]
    first_hop = [k for k in restore["edges"] if k.startswith("0-")]
    later = [k for k in restore["edges"] if not k.startswith("0-")]
    assert all(
        replay["edges"][k]["env_steps"] == restore["edges"][k]["env_steps"] for k in first_hop
    )
    assert all(replay["edges"][k]["env_steps"] > restore["edges"][k]["env_steps"] for k in later)
    assert p_eval["success_rate"] == r_eval["success_rate"]


def test_replay_prefix_without_origins():
    """A sim without origins(): fresh initial states; copies that miss the region are not ready."""
    from dirl_cli.envs.rooms.envdef import RoomsEnvDef
    from dirl_cli.envs.rooms.predicates import REGISTRY
    from dirl_cli.envs.rooms.sim import RoomsSim
    from dirl_cli.planning.replay import ReplayPrefix

    sim = RoomsSim(RoomsEnvDef(grid=(2, 1)))
    up = type("Up", (), {"act": staticmethod(lambda obs: np.tile([1.0, 0.0], (len(obs), 1)))})()
    target = REGISTRY.get("reach").bind((1, 0), sim.world.envdef)
    rows = np.zeros((8, 2))  # ignored: RoomsSim cannot say where a row started
    obs, ready, steps = ReplayPrefix(sim, [up], [target], horizon=21)(
        rows, np.random.default_rng(0)
    )
    assert ready.all() and np.all(target(obs) > 0) and steps >= 8 * 9
    _, ready, _ = ReplayPrefix(sim, [up], [target], horizon=5)(rows, np.random.default_rng(0))
    assert not ready.any()
    # each edge's own step limit (an edge whose route set a longer one): two edges up, each
    # given 21 steps, are ready; the first given 5 (it needs about 9) is not
    three = RoomsSim(RoomsEnvDef(grid=(3, 1)))
    t1 = REGISTRY.get("reach").bind((1, 0), three.world.envdef)
    t2 = REGISTRY.get("reach").bind((2, 0), three.world.envdef)
    long_first = ReplayPrefix(three, [up, up], [t1, t2], horizon=[21, 21])
    _, ready, _ = long_first(rows, np.random.default_rng(0))
    assert ready.all()
    _, ready, _ = ReplayPrefix(three, [up, up], [t1, t2], horizon=[5, 21])(
        rows, np.random.default_rng(0)
    )
    assert not ready.any()
    with pytest.raises(ValueError, match="2 step limits for a path of 1 edges"):
        ReplayPrefix(sim, [up], [target], horizon=[21, 21])


def test_replay_mode_resume_loads_the_path_policies(tmp_path):
    """--resume in replay mode: the replayed path's policies come from the run directory."""
    from dirl_cli.lifecycle.train import train
    from dirl_cli.run.checkpoint import read_manifest, write_json
    from dirl_cli.task.config import load_task

    task = tmp_path / "task.yaml"
    task.write_text(TASK.format(env=pointmass_env(tmp_path, "pm-replay", restorable=False)))
    run = tmp_path / "run"
    full = train(load_task(task), run)
    m = read_manifest(run).to_json()
    later = [k for k in m["edges"] if not k.startswith("0-")]
    for k in later:
        del m["edges"][k]
    m.update(status="interrupted", path=None)
    write_json(run / "manifest.json", m)
    again = train(run_dir=run, resume=True, trust_code=True)
    assert again.start_mode == "replay" and again.path == full.path
    for k in later:
        assert again.edges[k].successes == full.edges[k].successes
        assert again.edges[k].weights_sha256 == full.edges[k].weights_sha256


def test_user_module_that_fails_shows_its_own_traceback(tmp_path, monkeypatch, capsys):
    (tmp_path / "broken_preds.py").write_text(
        "import math\n\n\ndef helper():\n    return math.sqrt(-1.0)\n\n\nVALUE = helper()\n"
    )
    (tmp_path / "missing_dep.py").write_text("import not_a_real_package_xyz\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for mod, last in (
        ("broken_preds", "ValueError: math domain error"),
        ("missing_dep", "ModuleNotFoundError: No module named 'not_a_real_package_xyz'"),
    ):
        path = env_file(
            tmp_path,
            mod,
            f"kind: gymnasium\nenv_id: examples.pointmass:PointMassEnv\npredicates: {mod}\n",
        )
        with pytest.raises(SystemExit) as ex:
            app(["check", str(path)])
        err = capsys.readouterr().err
        lines = [x for x in err.splitlines() if not x.startswith("note: ")]  # what it imports
        assert ex.value.code == 1
        # one located dirl line first, then the user's traceback under it
        assert (
            lines[0].startswith(f"error: {path}:")
            and f"importing module `{mod}` failed" in lines[0]
        )
        assert str(tmp_path / f"{mod}.py") in err and lines[-1].strip() == last
        assert "importlib" not in err and "gymnasium_env.py" not in err
        if mod == "broken_preds":  # the frames of the user's code, with their lines
            assert "VALUE = helper()" in err and "return math.sqrt(-1.0)" in err
