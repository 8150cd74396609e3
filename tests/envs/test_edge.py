"""EdgeVecEnv: the Boolean edge monitor, the shaped reward, done freezing, step counting.

Hand-made sequences run on a scripted simulator whose observation *is* the predicate
values: column 0 is b (or b1), column 1 is b2, column 2 is the target's value.
"""

from __future__ import annotations

import numpy as np
import pytest

from dirl_cli.envs.edge import REWARD_CLIP, EdgeTask, EdgeVecEnv

B1, B2, TGT = 0, 1, 2


class ScriptSim:
    """Copy i starts at ``scripts[i][0]`` and moves to the next row of its script on every
    step it is active (staying on the last row); counts the rows it really stepped."""

    obs_dim = act_dim = state_dim = 3
    act_low = -np.ones(3)
    act_high = np.ones(3)
    can_restore = True

    def __init__(self, scripts):
        self.scripts = [np.asarray(s, dtype=np.float64) for s in scripts]
        self.stepped = 0

    def initial_states(self, n, rng):
        return np.stack([s[0] for s in self.scripts[:n]])

    def reset(self, states):
        self.k = np.zeros(len(states), dtype=int)
        return self._obs()

    def _obs(self):
        return np.stack([s[min(k, len(s) - 1)] for s, k in zip(self.scripts, self.k, strict=False)])

    def step(self, actions, active=None):
        active = np.ones(len(self.k), bool) if active is None else active
        self.stepped += int(active.sum())
        self.k = self.k + active
        return self._obs()

    def get_states(self):
        return self._obs()

    def close(self):
        pass


def col(i):
    return lambda obs: obs[:, i]


def task(scripts, horizon=10, then=False, needs_step=False, **kw) -> EdgeTask:
    sim = ScriptSim(scripts)
    return EdgeTask(
        sim=sim,
        start_states=sim.initial_states(len(scripts), None),
        target=col(TGT),
        safe_first=col(B1),
        safe_second=col(B2) if then else None,
        horizon=horizon,
        needs_step=needs_step,
        **kw,
    )


def run(t: EdgeTask, steps=None):
    """Reset each script at its start, then step: (env, per-step (reward, done, success))."""
    env = EdgeVecEnv(t, len(t.sim.scripts))
    env.reset(np.random.default_rng(0), t.start_states)
    out = []
    for _ in range(steps or t.horizon):
        _, r, d, s = env.step(np.zeros((env.n, 3)))
        out.append((r, d, s))
    return env, out


# rows: (b1, b2, target)
SAFE_FAR, SAFE_NEAR, SAFE_IN = (1, -1, -3), (1, -1, -1), (1, -1, 0.5)
UNSAFE = (-0.5, -1, -2)


def test_always_b_success_when_target_reached_safely():
    env, out = run(task([[SAFE_FAR, SAFE_NEAR, SAFE_IN, SAFE_IN]]))
    rewards = [r[0] for r, _, _ in out[:2]]
    assert rewards == [-1.0, 0.5]  # R_reach = target value, R_safe = min(0, b) = 0
    assert [bool(s[0]) for _, _, s in out[:3]] == [False, True, True]
    assert out[1][1][0] and env.success[0]
    assert out[2][0][0] == 0.0  # done: no more reward


def test_always_b_violation_ends_episode_and_never_succeeds():
    scripts = [[SAFE_FAR, UNSAFE, SAFE_IN]]
    env, out = run(task(scripts, horizon=5, absorb_violation=False))
    r, d, s = out[0]
    assert d[0] and not s[0] and not env.success[0]
    assert r[0] == pytest.approx(-2.0 - 0.5)  # target -2, R_safe = min(0, -0.5)
    # the episode goes on when asked to, but reaching the target later is no success
    env, out = run(task(scripts, horizon=5, end_on_violation=False))
    assert not out[0][1][0] and not out[1][2][0] and not env.success[0]
    assert out[1][0][0] == pytest.approx(0.5)  # reach reward still paid, b holds again


def test_absorbed_violation_charges_the_remaining_steps():
    # violation at step 1 of a 5-step edge: that step's reward counts for steps 1..5
    env, out = run(task([[SAFE_FAR, UNSAFE]], horizon=5))
    assert out[0][0][0] == pytest.approx(5 * (-2.0 - 0.5))
    assert env.steps_taken == 1
    assert out[0][1][0] and sum(r[0] for r, _, _ in out[1:]) == 0.0
    _, out = run(task([[SAFE_FAR, UNSAFE]], horizon=5, violation_penalty=-7.0))
    assert out[0][0][0] == pytest.approx(5 * (-2.5) - 7.0)


def test_violation_floor_charges_the_remaining_steps_the_floor():
    # the violating step earns its own reward once and the floor for each of the 4 left, so
    # a rollout that stays safe a step longer scores higher
    _, out = run(task([[SAFE_FAR, UNSAFE]], horizon=5, violation_floor=-9.0))
    assert out[0][0][0] == pytest.approx(-2.5 + 4 * -9.0)
    env, late = run(task([[SAFE_FAR, SAFE_FAR, UNSAFE]], horizon=5, violation_floor=-9.0))
    assert sum(r[0] for r, _, _ in late) == pytest.approx(-3.0 - 2.5 + 3 * -9.0)
    assert sum(r[0] for r, _, _ in late) > out[0][0][0] and env.steps_taken == 2


def test_unsafe_penalty_sticks_when_the_episode_goes_on():
    t = task(
        [[SAFE_FAR, UNSAFE, SAFE_NEAR, SAFE_NEAR]],
        horizon=4,
        end_on_violation=False,
        violation_penalty=-10.0,
        unsafe_penalty=-3.0,
    )
    _, out = run(t)
    rewards = [float(r[0]) for r, _, _ in out]
    assert rewards == pytest.approx([-2.5 - 10.0, -1.0 - 3.0, -1.0 - 3.0, -1.0 - 3.0])


def test_unsafe_start_is_done_at_reset():
    env = EdgeVecEnv(task([[UNSAFE, SAFE_IN]]), 1)
    env.reset(np.random.default_rng(0), np.zeros((1, 3)))
    assert env.done[0] and not env.success[0]


def test_b1_then_b2_with_psi():
    # rows: (b1, b2, target). b1 b1 b2 b2+target: success at step 3
    seq = [(1, -1, -3), (1, -2, -2), (-1, 1, -1), (-1, 1, 0.5)]
    _, out = run(task([seq], then=True))
    assert [bool(s[0]) for _, _, s in out[:3]] == [False, False, True]
    # R_safe: while psi (b1 held so far) min(0, max(b1, b2)); once not psi min(0, b2)
    assert out[0][0][0] == pytest.approx(-2.0 + 0.0)
    assert out[1][0][0] == pytest.approx(-1.0 + 0.0)


def test_b1_then_b2_rejects_going_back_and_empty_parts():
    back = [(1, -1, -3), (-1, 1, -2), (1, -1, 0.5)]  # b1, b2, then b1 only: broken
    direct = [(-1, 1, -3), (-1, 1, 0.5)]  # no b1 prefix at all: s0 must satisfy b1
    stays = [(1, -1, -3), (1, -1, 0.5)]  # target while only b1: no b2 part yet
    both = [(1, 1, -3), (1, 1, 0.5)]  # b1 and b2 at once: the split can go anywhere
    t = task([back, direct, stays, both], then=True)
    env, out = run(t)
    assert env.success.tolist() == [False, False, False, True]
    assert env.done[:2].all()  # the first two can never succeed: ended
    # b2 after psi is lost: R_safe = min(0, b2)
    neg = [(1, -1, -3), (-0.5, -2, -2)]
    _, out = run(task([neg], then=True, end_on_violation=False))
    assert out[0][0][0] == pytest.approx(-2.0 - 0.5)  # psi still held before: max(b1, b2)
    assert out[1][0][0] == pytest.approx(-2.0 - 2.0)  # psi lost: min(0, b2)


def test_needs_step():
    in_target = [SAFE_IN, SAFE_IN]
    env = EdgeVecEnv(task([in_target]), 1)
    env.reset(np.random.default_rng(0), np.zeros((1, 3)))
    assert env.success[0] and env.done[0]  # an initial source may succeed with 0 steps
    env, out = run(task([in_target], needs_step=True), steps=1)
    assert out[0][2][0] and env.steps_taken == 1  # a non-initial one needs a step


def test_done_episodes_are_frozen_and_not_counted():
    scripts = [[SAFE_FAR, SAFE_IN], [SAFE_FAR, SAFE_NEAR, SAFE_NEAR, SAFE_IN], [SAFE_FAR] * 3]
    t = task(scripts, horizon=4)
    env = EdgeVecEnv(t, 3)
    obs0 = env.reset(np.random.default_rng(0), t.start_states)
    steps = [env.step(np.zeros((3, 3))) for _ in range(4)]
    obs, r, d, s = zip(*steps, strict=True)
    # episode 0 finished at step 1: frozen obs, zero reward, success kept
    assert all(np.array_equal(o[0], scripts[0][1]) for o in obs)
    assert all(x[0] == 0.0 for x in r[1:]) and all(x[0] for x in s)
    assert [bool(x[1]) for x in d] == [False, False, True, True]
    assert [bool(x[2]) for x in d] == [False, False, False, True]  # horizon
    # steps: episode 0 once, episode 1 three times, episode 2 four times
    assert env.steps_taken == t.sim.stepped == 1 + 3 + 4
    assert np.array_equal(obs0[2], scripts[2][0])
    env.reset(np.random.default_rng(0), t.start_states)
    env.step(np.zeros((3, 3)))
    assert env.steps_taken == 8 + 3  # accumulates over resets


def test_reset_draws_from_the_pool():
    t = task([[SAFE_FAR]] * 4)
    env = EdgeVecEnv(t, 4)
    obs = env.reset(np.random.default_rng(0))
    assert obs.shape == (4, 3)


def test_infinite_predicates_are_clipped():
    def target(obs):
        return np.full(len(obs), -np.inf)

    def true(obs):
        return np.full(len(obs), np.inf)

    sim = ScriptSim([[SAFE_FAR, SAFE_FAR]])
    t = EdgeTask(sim, sim.initial_states(1, None), target, true, None, 3, False)
    env = EdgeVecEnv(t, 1)
    env.reset(np.random.default_rng(0))
    _, r, _, _ = env.step(np.zeros((1, 3)))
    assert r[0] == -REWARD_CLIP


def test_steps_taken_on_the_rooms_world():
    from dirl_cli.envs.rooms.envdef import RoomsEnvDef
    from dirl_cli.envs.rooms.predicates import REGISTRY
    from dirl_cli.envs.rooms.sim import RoomsSim

    envdef = RoomsEnvDef(grid=(2, 2))
    sim = RoomsSim(envdef)
    t = EdgeTask(
        sim,
        sim.initial_states(50, np.random.default_rng(0)),
        REGISTRY.get("reach").bind((1, 0), envdef),
        lambda o: np.full(len(o), np.inf),
        None,
        12,
        False,
    )
    env = EdgeVecEnv(t, 50)
    env.reset(np.random.default_rng(1))
    active_sum = 0
    up = np.tile([1.0, 0.0], (50, 1))  # full speed along the rows: 10 steps to (1, 0)
    while not env.done.all():
        active_sum += int((~env.done).sum())
        env.step(up)
    assert env.steps_taken == active_sum
    assert env.success.all() and env.t <= 12
