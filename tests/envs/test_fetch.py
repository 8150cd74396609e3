"""FetchSim: the VecSim contract, exact v4 dynamics, and state save/restore."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("gymnasium_robotics")

from dirl_cli.envs.base import VecSim
from dirl_cli.envs.fetch import OBS_DIM, FetchSim

POS = np.r_[0:6]  # grip and object positions in the observation


@pytest.fixture(scope="module")
def sim():
    s = FetchSim(n=2)
    yield s
    s.close()


def _gym_obs(o: dict) -> np.ndarray:
    return np.concatenate(
        [o["observation"], o["desired_goal"], o["desired_goal"] - o["achieved_goal"]]
    )


def test_implements_vecsim(sim):
    assert isinstance(sim, VecSim)
    assert (sim.obs_dim, sim.act_dim, sim.state_dim) == (31, 4, 304)
    assert sim.can_restore
    np.testing.assert_array_equal(sim.act_low, -np.ones(4))
    np.testing.assert_array_equal(sim.act_high, np.ones(4))


def test_initial_states_are_seeded_and_observed(sim):
    a = sim.initial_states(5, np.random.default_rng(3))
    b = sim.initial_states(5, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert a.shape == (5, sim.state_dim)
    obs = sim.reset(a)
    assert obs.shape == (5, OBS_DIM)
    # block on the table, goal and goal - object as stored
    np.testing.assert_allclose(obs[:, 5], 0.4249, atol=1e-3)
    np.testing.assert_array_equal(obs[:, 25:28], a[:, 294:297])
    np.testing.assert_allclose(obs[:, 28:31], obs[:, 25:28] - obs[:, 3:6])
    np.testing.assert_allclose(obs[:, 6:9], obs[:, 3:6] - obs[:, 0:3])
    assert len(np.unique(obs[:, 3])) == 5  # object positions differ


def test_steps_exactly_like_gymnasium_env_step(sim):
    """The lean step reproduces FetchPickAndPlace-v4's env.step, observation for observation."""
    import mujoco

    rng = np.random.default_rng(0)
    start = sim.initial_states(1, rng)
    obs = sim.reset(start)
    env = sim.env  # the template env, driven through its own step
    env.reset(seed=0)
    mujoco.mj_setState(env.model, env.data, start[0, :294], mujoco.mjtState.mjSTATE_INTEGRATION)
    mujoco.mj_forward(env.model, env.data)
    env.goal = start[0, 294:297].copy()
    np.testing.assert_array_equal(obs[0], _gym_obs(env._get_obs()))
    for _ in range(25):
        a = rng.uniform(-1.3, 1.3, size=(1, 4))  # out of bounds on purpose: both clip
        obs = sim.step(a)
        ref = _gym_obs(env.step(a[0])[0])
        np.testing.assert_allclose(obs[0], ref, rtol=0, atol=1e-12)


def _continue(sim: FetchSim, states: np.ndarray, actions: np.ndarray) -> np.ndarray:
    sim.reset(states)
    return np.stack([sim.step(a) for a in actions])


def test_restored_state_continues_like_the_original(sim):
    """Save after some random steps; the restored copy follows the original within 2 mm."""
    rng = np.random.default_rng(1)
    start = sim.initial_states(2, rng)
    sim.reset(start)
    for _ in range(8):
        sim.step(rng.uniform(-1, 1, size=(2, 4)))
    saved = sim.get_states()
    actions = rng.uniform(-1, 1, size=(20, 2, 4))
    original = np.stack([sim.step(a) for a in actions])  # the run goes on

    other = FetchSim(n=1)  # a different simulator, restored from the flat state
    try:
        restored = _continue(other, saved, actions)
    finally:
        other.close()
    err = np.abs(restored[..., POS] - original[..., POS]).max()
    assert err < 2e-3
    # with the mocap re-sync pose in the state it is in fact exact
    np.testing.assert_allclose(restored, original, rtol=0, atol=1e-9)


def test_restore_without_the_resync_pose_drifts(sim):
    """Why the state carries the gripper's re-sync pose: without it, restores drift."""
    rng = np.random.default_rng(2)
    sim.reset(sim.initial_states(1, rng))
    for _ in range(6):
        sim.step(rng.uniform(-1, 1, size=(1, 4)))
    saved = sim.get_states()
    actions = rng.uniform(-1, 1, size=(20, 1, 4))
    good = _continue(sim, saved, actions)
    stale = saved.copy()
    sim.reset(saved)
    stale[:, 297:] = sim._sync_pose(sim._datas[0])  # the pose mj_forward gives instead
    bad = _continue(sim, stale, actions)
    assert np.abs(bad[..., POS] - good[..., POS]).max() > 1e-5


def test_inactive_copies_are_not_stepped(sim):
    rng = np.random.default_rng(4)
    start = sim.initial_states(3, rng)
    obs0 = sim.reset(start)
    active = np.array([True, False, True])
    for _ in range(5):
        obs = sim.step(rng.uniform(-1, 1, size=(3, 4)), active)
    np.testing.assert_array_equal(obs[1], obs0[1])
    np.testing.assert_array_equal(sim.get_states()[1], start[1])
    assert np.abs(obs[0, :3] - obs0[0, :3]).max() > 1e-3


def test_batch_size_follows_reset(sim):
    rng = np.random.default_rng(5)
    states = sim.initial_states(4, rng)
    assert sim.reset(states).shape == (4, OBS_DIM)
    assert sim.step(np.zeros((4, 4))).shape == (4, OBS_DIM)
    assert sim.reset(states[:1]).shape == (1, OBS_DIM)
    with pytest.raises(ValueError, match="actions must have shape"):
        sim.step(np.zeros((4, 4)))
    with pytest.raises(ValueError, match="states must have shape"):
        sim.reset(states[:, :10])
