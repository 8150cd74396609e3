"""Fetch pick-and-place as a :class:`~dirl_cli.envs.base.VecSim` (paper, "Case Study: Fetch").

``n`` copies of gymnasium-robotics ``FetchPickAndPlace-v4`` share one ``MjModel`` and step
in lockstep, each with its own ``MjData``. One gymnasium env is built as a *template*: it
supplies the model (with its mocap welds set up) and draws start states with its own
``reset`` (object position and goal). Stepping does not go through ``env.step``: it
repeats the v4 step exactly (checked against ``env.step`` in ``tests/envs/test_fetch.py``)
without its per-step name lookups, reward and info, and it never renders. There is
no time limit here: dirl's edge horizons apply.

Observation (31): the env's 25-dim ``observation`` (grip position 0:3, object position
3:6, object relative to grip 6:9, finger displacements 9:11, ...), the desired goal
(3) and goal minus object position (3).

State (304, flat float64):

* ``[0:294]`` ``mujoco.mj_getState(..., mjSTATE_INTEGRATION)`` (time, qpos, qvel, ctrl,
  applied forces, mocap pose, ...);
* ``[294:297]`` the episode's desired goal;
* ``[297:304]`` the mocap re-sync pose: the gripper body's ``xpos`` (3) and ``xquat``
  (4) as the last step left them. Every v4 step first moves the mocap target to this
  pose and then adds the action's displacement; MuJoCo leaves it one sub-step stale
  (``mj_step`` computes positions before integrating), so ``mj_setState`` +
  ``mj_forward`` alone would re-sync to the current pose and drift by up to ~7 mm
  over 20 steps. With it a restored copy continues exactly like the original.

After :meth:`FetchSim.reset` the observation is computed by ``mj_forward`` at the
restored state; the original run's observation at that moment was computed one
sub-step earlier (the same staleness), so the two differ by at most one sub-step of
motion (2 ms); every later observation matches.

Copies are stepped one after another (almost all of a step is ``mj_step`` with 20
sub-steps), so a batch costs its active copies (measured: docs/benchmarks.md, "Fetch (TD3)").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from dirl_cli.envs.defs import FetchEnvDef

OBS_DIM = 31
ACT_DIM = 4
SYNC_DIM = 7  # gripper body xpos (3) + xquat (4)
_ROT_DELTA = np.array([1.0, 0.0, 1.0, 0.0])  # v4 adds this to the body quaternion, as is
_POS_SCALE = 0.05  # v4: maximum mocap displacement per step (m)


def make_template_env(gym_id: str = "FetchPickAndPlace-v4") -> Any:
    """The raw gymnasium-robotics env (no TimeLimit, checker or other wrapper, no rendering)."""
    import contextlib
    import io

    import gymnasium as gym

    # its import prints a notice about Adroit reward versions, irrelevant to Fetch
    with contextlib.redirect_stderr(io.StringIO()):
        import gymnasium_robotics

    gym.register_envs(gymnasium_robotics)
    return gym.make(gym_id, disable_env_checker=True).unwrapped


# names of the observation coordinates (recorded by `dirl export`)
OBS_NAMES = (
    [f"grip_{a}" for a in "xyz"]
    + [f"object_{a}" for a in "xyz"]
    + [f"object_rel_{a}" for a in "xyz"]
    + ["finger_0", "finger_1"]
    + [f"object_rot_{a}" for a in "xyz"]
    + [f"object_velp_{a}" for a in "xyz"]
    + [f"object_velr_{a}" for a in "xyz"]
    + [f"grip_velp_{a}" for a in "xyz"]
    + ["finger_vel_0", "finger_vel_1"]
    + [f"goal_{a}" for a in "xyz"]
    + [f"goal_minus_object_{a}" for a in "xyz"]
)


class FetchSim:
    """``n`` copies of FetchPickAndPlace, stepped together (see the module docstring).

    The batch size follows the last :meth:`reset` (its number of rows); ``n`` given here
    only pre-allocates. Only active copies are simulated by :meth:`step`.
    """

    obs_dim = OBS_DIM
    obs_names = OBS_NAMES
    act_dim = ACT_DIM
    can_restore = True

    def __init__(self, envdef: FetchEnvDef | None = None, n: int = 1):
        import mujoco

        self._mj = mujoco
        self.envdef = envdef or FetchEnvDef()
        self.env = make_template_env(self.envdef.gym_id)
        env = self.env
        m = env.model
        self.model = m
        self.n_substeps = int(env.n_substeps)
        self.dt = float(env.dt)
        self._flag = mujoco.mjtState.mjSTATE_INTEGRATION
        self._mj_dim = int(mujoco.mj_stateSize(m, self._flag))
        self.state_dim = self._mj_dim + 3 + SYNC_DIM
        self.act_low = -np.ones(ACT_DIM)
        self.act_high = np.ones(ACT_DIM)

        names = env._model_names
        site = names.site_name2id
        self._grip_site = site["robot0:grip"]
        self._obj_site = site["object0"]
        # the one weld: mocap body -> gripper body (as gymnasium_robotics' reset_mocap2body_xpos)
        welds = [i for i in range(m.neq) if m.eq_type[i] == mujoco.mjtEq.mjEQ_WELD]
        if len(welds) != 1 or m.nmocap != 1:
            raise RuntimeError(f"{self.envdef.gym_id}: expected one mocap weld, got {len(welds)}")
        b1, b2 = int(m.eq_obj1id[welds[0]]), int(m.eq_obj2id[welds[0]])
        self._weld_body = b2 if m.body_mocapid[b1] != -1 else b1
        # gripper_state / gripper_vel: the last two "robot*" joints, as robot_get_obs
        robot = [j for j in names.joint_names if j.startswith("robot")][-2:]
        jid = [names.joint_name2id[j] for j in robot]
        self._finger_qadr = np.array([m.jnt_qposadr[j] for j in jid])
        self._finger_vadr = np.array([m.jnt_dofadr[j] for j in jid])
        # position actuators: ctrl = qpos of the driven joint + gripper action
        self._act_qadr = np.array([m.jnt_qposadr[m.actuator_trnid[i, 0]] for i in range(m.nu)])
        self._act_relative = np.array([m.actuator_biastype[i] != 0 for i in range(m.nu)])
        self._jacp = np.zeros((3, m.nv))
        self._jacr = np.zeros((3, m.nv))

        self._datas: list[Any] = []
        self._goals = np.zeros((0, 3))
        self._sync = np.zeros((0, SYNC_DIM))
        self._obs = np.zeros((0, OBS_DIM))
        self._resize(n)

    # -- batch bookkeeping -------------------------------------------------------------

    @property
    def n(self) -> int:
        return len(self._goals)

    def _resize(self, n: int) -> None:
        while len(self._datas) < n:
            self._datas.append(self._mj.MjData(self.model))
        if n != self.n:
            self._goals = np.zeros((n, 3))
            self._sync = np.zeros((n, SYNC_DIM))
            self._obs = np.zeros((n, OBS_DIM))

    # -- observations ------------------------------------------------------------------

    def _observe(self, d: Any, goal: np.ndarray, out: np.ndarray) -> None:
        """Fill ``out`` (31,) exactly as v4's ``_get_obs`` would, plus goal and goal - object."""
        mj, m = self._mj, self.model
        dt = self.dt
        grip = d.site_xpos[self._grip_site]
        obj = d.site_xpos[self._obj_site]
        jacp, jacr = self._jacp, self._jacr
        mj.mj_jacSite(m, d, jacp, None, self._grip_site)
        grip_velp = (jacp @ d.qvel) * dt
        mj.mj_jacSite(m, d, jacp, jacr, self._obj_site)
        obj_velp = (jacp @ d.qvel) * dt - grip_velp
        obj_velr = (jacr @ d.qvel) * dt
        out[0:3] = grip
        out[3:6] = obj
        out[6:9] = obj - grip
        out[9:11] = d.qpos[self._finger_qadr]
        out[11:14] = _mat2euler(d.site_xmat[self._obj_site])
        out[14:17] = obj_velp
        out[17:20] = obj_velr
        out[20:23] = grip_velp
        out[23:25] = d.qvel[self._finger_vadr] * dt
        out[25:28] = goal
        out[28:31] = goal - obj

    def _sync_pose(self, d: Any) -> np.ndarray:
        b = self._weld_body
        return np.concatenate([d.xpos[b], d.xquat[b]])

    # -- VecSim ------------------------------------------------------------------------

    def initial_states(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` start states of the env's own reset (object and goal), seeded from ``rng``."""
        env, mj = self.env, self._mj
        out = np.empty((n, self.state_dim))
        for i, seed in enumerate(rng.integers(0, 2**31 - 1, size=n)):
            env.reset(seed=int(seed))
            mj.mj_getState(self.model, env.data, out[i, : self._mj_dim], self._flag)
            out[i, self._mj_dim : self._mj_dim + 3] = env.goal
            out[i, self._mj_dim + 3 :] = self._sync_pose(env.data)
        return out

    def reset(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=np.float64)
        if states.ndim != 2 or states.shape[1] != self.state_dim:
            raise ValueError(f"states must have shape (n, {self.state_dim}), got {states.shape}")
        n, k = len(states), self._mj_dim
        self._resize(n)
        mj, m = self._mj, self.model
        for i in range(n):
            d = self._datas[i]
            mj.mj_setState(m, d, states[i, :k], self._flag)
            mj.mj_forward(m, d)
        self._goals[:] = states[:, k : k + 3]
        self._sync[:] = states[:, k + 3 :]
        for i in range(n):
            self._observe(self._datas[i], self._goals[i], self._obs[i])
        return self._obs.copy()

    def step(self, actions: np.ndarray, active: np.ndarray | None = None) -> np.ndarray:
        actions = np.clip(np.asarray(actions, dtype=np.float64), self.act_low, self.act_high)
        if actions.shape != (self.n, ACT_DIM):
            raise ValueError(f"actions must have shape ({self.n}, {ACT_DIM}), got {actions.shape}")
        idx = range(self.n) if active is None else np.flatnonzero(active)
        mj, m = self._mj, self.model
        for i in idx:
            d = self._datas[i]
            a = actions[i]
            # v4 _set_action: ctrl relative to the finger joints, then mocap re-sync + delta
            d.ctrl[:] = np.where(self._act_relative, d.qpos[self._act_qadr] + a[3], a[3])
            d.mocap_pos[0] = self._sync[i, :3] + a[:3] * _POS_SCALE
            d.mocap_quat[0] = self._sync[i, 3:] + _ROT_DELTA
            mj.mj_step(m, d, nstep=self.n_substeps)
            self._sync[i] = self._sync_pose(d)
            self._observe(d, self._goals[i], self._obs[i])
        return self._obs.copy()

    def get_states(self) -> np.ndarray:
        k = self._mj_dim
        out = np.empty((self.n, self.state_dim))
        for i in range(self.n):
            self._mj.mj_getState(self.model, self._datas[i], out[i, :k], self._flag)
        out[:, k : k + 3] = self._goals
        out[:, k + 3 :] = self._sync
        return out

    def close(self) -> None:
        self._datas.clear()
        self.env.close()


def _mat2euler(flat: np.ndarray) -> np.ndarray:
    """gymnasium_robotics.utils.rotations.mat2euler for one row-major 3x3 matrix (9,)."""
    m00, m01, m02, m10, m11, m12, _, _, m22 = flat
    cy = np.sqrt(m22 * m22 + m12 * m12)
    if cy > np.finfo(np.float64).eps * 4.0:
        return np.array([-np.arctan2(m12, m22), -np.arctan2(-m02, cy), -np.arctan2(m01, m00)])
    return np.array([0.0, -np.arctan2(-m02, cy), -np.arctan2(-m10, m11)])


class FetchTimeScale:
    """Fetch's :class:`~dirl_cli.envs.abilities.TimeScale`: 40 steps per edge, the shipped
    Fetch tasks' measured setting (docs/benchmarks.md, "Fetch (TD3)")."""

    def __init__(self, envdef: FetchEnvDef):
        self.envdef = envdef

    def steps_per_edge(self) -> int:
        return 40

    def describe(self) -> str:
        return "the shipped Fetch tasks' measured 40 steps"
