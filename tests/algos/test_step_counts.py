"""Every learner reports every simulated step, replayed path prefixes included.

A counting simulator wraps the rooms world and counts the copies it really stepped; in
replay mode (``can_restore`` False) each edge episode first replays a path prefix
(:class:`~dirl_cli.planning.replay.ReplayPrefix`), whose steps are simulated too.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torch")

from dirl_cli.algos import ars, td3
from dirl_cli.algos.nets import init_mlp
from dirl_cli.envs.edge import EdgeTask
from dirl_cli.envs.rooms.envdef import RoomsEnvDef
from dirl_cli.envs.rooms.predicates import REGISTRY as ROOMS
from dirl_cli.envs.rooms.sim import RoomsSim
from dirl_cli.planning.replay import ReplayPrefix

ROOMS2 = RoomsEnvDef(grid=(2, 2))


class CountingSim(RoomsSim):
    """The rooms world, counting every copy it steps (and it cannot restore states)."""

    def __init__(self, envdef: RoomsEnvDef, can_restore: bool):
        super().__init__(envdef)
        self.can_restore = can_restore
        self.stepped = 0

    def step(self, actions, active=None):
        n = len(actions) if active is None else int(np.count_nonzero(active))
        self.stepped += n
        return super().step(actions, active)


def always(obs: np.ndarray) -> np.ndarray:
    return np.full(len(obs), np.inf)


def edge(replay: bool) -> tuple[EdgeTask, CountingSim]:
    rng = np.random.default_rng(0)
    sim = CountingSim(ROOMS2, can_restore=not replay)
    task = EdgeTask(
        sim=sim,
        start_states=sim.initial_states(50, rng),
        target=ROOMS.get("reach").bind((1, 1), ROOMS2),
        safe_first=always,
        safe_second=None,
        horizon=15,
        needs_step=True,
    )
    if replay:  # an untrained prefix policy towards room (1, 0): it steps, mostly fails
        prefix_policy = init_mlp(2, 2, (8,), -np.ones(2), np.ones(2), rng)
        target = ROOMS.get("reach").bind((1, 0), ROOMS2)
        task.prefix = ReplayPrefix(sim, [prefix_policy], [target], horizon=10)
    return task, sim


@pytest.mark.parametrize("replay", [False, True], ids=["restore", "replay"])
@pytest.mark.parametrize("algo", ["ars", "td3"])
def test_reported_env_steps_are_every_simulated_step(algo, replay):
    task, sim = edge(replay)
    rng = np.random.default_rng(1)
    if algo == "td3":
        cfg = td3.TD3Config(hidden=(16,), batch_size=32, learning_starts=100, train_every=50,
                            gradient_steps=2, n_envs=4)  # fmt: skip
        res = td3.learn(task, cfg, rng, episodes=40)
    else:
        res = ars.learn(task, ars.ARSConfig(hidden=(8,), directions=4, top=2), rng, episodes=40)
    assert sim.stepped > 0
    assert res.env_steps == sim.stepped
    assert res.log[-1]["env_steps"] == sim.stepped
    if algo == "td3" and replay:  # the edge-episode transitions alone are fewer
        assert res.log[-1]["transitions"] < sim.stepped
