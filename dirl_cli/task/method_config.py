"""The settings of the methods (``train.<method>`` of a task file), as config dataclasses.

:func:`dirl_cli.task.config.load_task` fills and checks them through the method registry
(:data:`dirl_cli.core.registry.METHODS`) without importing any method, so a task file is read
without the method's code (and no method module is imported by loading a task). Each
method reads its settings as ``ctx.task.method_config``.

They contain the learners' settings rather than copy them: QRM/CRM/HRM's are TD3's
(:class:`~dirl_cli.algos.td3.TD3Update`) with the reference's defaults, SPECTRL/TLTL's are
ARS's on whole rollouts (:class:`~dirl_cli.algos.rollout_ars.RolloutARSConfig`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Annotated

from dirl_cli.algos.rollout_ars import RolloutARSConfig
from dirl_cli.algos.td3 import TD3Update
from dirl_cli.core.limits import (
    BUFFER_WHY,
    EPISODES_WHY,
    MAX_BATCH,
    MAX_BUFFER,
    MAX_EPISODES,
    MAX_LAYERS,
    MAX_ROLLOUTS,
    MAX_STEPS,
    MAX_WIDTH,
    ROLLOUTS_WHY,
    STEPS_WHY,
    WIDTH_WHY,
)
from dirl_cli.files.dataclass_yaml import Len, OneOf, Range, new_defaults

MAX_ROUNDS = 10_000  # R-avi's outer_iterations' upper bound

# ---------------------------------------------------------------------------------------
# QRM, CRM, HRM


@dataclass
@new_defaults(
    gamma=0.99,
    tau=0.01,
    buffer_size=1_000_000,
    train_every=120,
    gradient_steps=50,
    batch_size=100,
    exploration_noise=0.2,
    hidden=(30, 30),
)
class RMConfig(TD3Update):
    """Settings of QRM and CRM: TD3's (defaults: the reference's rooms DDPG settings, its
    parameter noise 0.2 as the action noise; ``batch_size`` and ``buffer_size`` count real
    steps, each times the copies per step: CRM's machine states, HRM's options) and the
    run's budget, horizon and curve. The budget is 10x below the reference's 2e6-step floor
    for 9 rooms."""

    env_steps: Annotated[int, Range(1, MAX_EPISODES, why=EPISODES_WHY)] = 200_000
    """Training budget: real environment steps (the reference's `num_timesteps`)."""
    horizon_per_target: Annotated[int, Range(1, MAX_STEPS, why=STEPS_WHY)] = 20
    """m in the episode horizon H = m * d + c (d: letters from the initial machine state to done)."""
    horizon_extra: Annotated[int, Range(0, MAX_STEPS, why=STEPS_WHY)] = 30
    """c in H = m * d + c."""
    eval_every: Annotated[int, Range(1, MAX_EPISODES)] = 10_000
    """Env steps between learning-curve points (and checkpoints)."""
    eval_episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 50
    """Fresh rollouts per curve point, judged by the spec's monitor (not counted)."""
    progress_reward: Annotated[float, Range(0, 1e9, open_lo=True)] = 1.0
    """Reward of a machine progress edge (the reference: 1 in rooms, 50 on Fetch)."""
    violation_penalty: Annotated[float, Range(-1e12, 0)] | None = None
    """Reward of every edge into the machine's sink (the step the spec is violated for
    good; the reference: 0). None: the lowest penalty with which no violating episode
    scores above a satisfying one (:func:`dirl_cli.methods.product.auto_violation_penalty`);
    0: the reference's."""
    loop_reward_bound: Annotated[float, Range(0, 1e9, open_lo=True)] | None = None
    """B, the largest |loop reward| the world pays, which the automatic violation penalty
    is built on. None: rooms, the grid's L1 extent (no point is farther from a box);
    elsewhere 10."""

    def budgeted(self, env_steps: int) -> RMConfig:
        """These settings under a budget of ``env_steps`` (``dirl compare --budget``), with a
        curve point every 1/15 of it, so that every budget gives a curve of ~15 points."""
        return replace(self, env_steps=env_steps, eval_every=max(1, -(-env_steps // 15)))

    def td3(self, copies: int) -> RMConfig:
        """These settings with batch and buffer scaled by ``copies`` experiences per step."""
        return replace(
            self,
            buffer_size=self.buffer_size * copies,
            batch_size=self.batch_size * copies,
            hidden=tuple(self.hidden),
        )


@dataclass
class HRMConfig(RMConfig):
    """Settings of HRM: those of QRM/CRM plus the option rewards and the controller's."""

    r_max: float = 1000.0
    """Option reward added when the machine takes the option's edge."""
    r_min: float = -1000.0
    """Option reward added when the machine leaves the option's state by another edge
    (the reference meant -1000 but ran 0; :mod:`dirl_cli.methods.hrm`)."""
    controller: Annotated[str, OneOf(("tabular", "dqn"))] = "tabular"
    """The high-level controller: a Q table over (machine state, option), or a DQN on the
    features and a one-hot of the machine state (the reference's; :mod:`dirl_cli.methods.hrm`)."""
    controller_lr: Annotated[float, Range(0, 1, open_lo=True)] = 0.1
    """Step size of the tabular controller's SMDP update."""
    controller_epsilon: Annotated[float, Range(0, 1)] = 0.1
    """Exploration of the controller while training (the reference's fixed 0.1)."""
    controller_gamma: Annotated[float, Range(0, 1, open_lo=True)] = 0.99
    """Discount of the controller's SMDP target."""
    dqn_lr: Annotated[float, Range(0, 1e9, open_lo=True)] = 1e-3
    """Adam learning rate of the DQN controller."""
    dqn_hidden: Annotated[
        tuple[Annotated[int, Range(1, MAX_WIDTH, why=WIDTH_WHY)], ...], Len(1, MAX_LAYERS)
    ] = (30, 30)
    """Hidden ReLU layers of the DQN controller."""
    dqn_buffer: Annotated[int, Range(1, MAX_BUFFER, why=BUFFER_WHY)] = 50_000
    """Replay capacity of the DQN controller, in decisions."""
    dqn_batch: Annotated[int, Range(1, MAX_BATCH)] = 32
    """Decisions per update of the DQN controller."""
    dqn_learning_starts: Annotated[int, Range(1, MAX_EPISODES)] = 100
    """Decisions stored before the DQN controller's first update (then one per decision)."""
    dqn_target_every: Annotated[int, Range(1, MAX_EPISODES)] = 100
    """Updates between copies of the DQN controller into its target network."""
    dqn_grad_clip: Annotated[float, Range(0, 1e9, open_lo=True)] = 10.0
    """Norm to which each of the DQN controller's gradient tensors is clipped."""


# ---------------------------------------------------------------------------------------
# R-avi


RAVI_VARIANTS = ("reference", "strengthened")


@dataclass
class RAVIConfig:
    """Settings of R-avi (defaults: the reference code's)."""

    variant: Annotated[str, OneOf(RAVI_VARIANTS)] = "reference"
    """``reference``: the AVI code's ARS settings and no early stopping
    (:mod:`dirl_cli.methods.ravi`); ``strengthened``: the task file's ``train.ars`` with
    DiRL's stopping rules."""

    outer_iterations: Annotated[int, Range(1, MAX_ROUNDS)] = 30
    """Rounds of option training, model estimation and value iteration."""
    option_episodes: Annotated[int, Range(1, MAX_EPISODES, why=EPISODES_WHY)] = 12_000
    """ARS budget per option per round, in episodes (the reference: 200 iterations of 30
    directions, 12000 rollouts); ARS may stop earlier once the option is solved."""
    smdp_rollouts: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 50
    """Rollouts per option that estimate the abstract model."""
    sample_rollouts: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 200
    """Rollouts per option on the greedy path that grow the next region's start states."""
    region_samples: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 200
    """States drawn uniformly from a region that has no reached states yet."""
    eval_episodes: Annotated[int, Range(1, MAX_ROLLOUTS, why=ROLLOUTS_WHY)] = 50
    """Fresh rollouts per curve point, judged by the spec's monitor (not counted)."""
    gamma: Annotated[float, Range(0, 1)] = 0.99
    """Discount per step in the abstract model."""
    bonus: Annotated[float, Range(0, 1e9, open_lo=True)] = 10.0
    """Abstract reward for reaching a final region."""
    vi_sweeps: Annotated[int, Range(1, 1_000_000)] = 500
    """Value-iteration sweeps."""
    warm_start: bool = True
    """Continue each option's ARS from its last round's policy (the reference's way);
    false retrains every option from scratch each round."""
    env_steps: Annotated[int, Range(1, MAX_EPISODES, why=EPISODES_WHY)] | None = None
    """Budget in counted env steps: no round starts once it is reached (the round that
    crosses it finishes). None: only ``outer_iterations`` limits the run."""

    def budgeted(self, env_steps: int) -> RAVIConfig:
        """These settings under a budget of ``env_steps`` (``dirl compare --budget``): the
        budget, not the round count, ends the run."""
        return replace(self, env_steps=env_steps, outer_iterations=MAX_ROUNDS)


@dataclass
class RAVIPlusConfig(RAVIConfig):
    """Settings of the strengthened R-avi (``--method ravi-plus``): R-avi's, with the task
    file's ARS, DiRL's stopping rules and DiRL's retries (``train.edge_retries``)."""

    variant: Annotated[str, OneOf(RAVI_VARIANTS)] = "strengthened"
    """As R-avi's; ``ravi-plus`` defaults to ``strengthened``."""


# ---------------------------------------------------------------------------------------
# SPECTRL, TLTL


@dataclass
class RolloutMethodConfig(RolloutARSConfig):
    """Settings shared by SPECTRL and TLTL (``train.spectrl`` / ``train.tltl``): ARS on
    whole rollouts (its iterations chosen per task when not given) and the horizon."""

    iterations: Annotated[int, Range(1, 10**7)] | None = None
    """ARS iterations; None: the reference's for the paper's rooms tasks (1000 or 1500),
    else 1000, or no limit when ``env_steps`` is set."""
    env_steps: Annotated[int, Range(1, 10**13)] | None = None
    """Budget in env steps (training and curve rollouts); no iteration starts that would
    pass it. None: only ``iterations`` limits the run."""
    edge_horizon: Annotated[int, Range(1, MAX_STEPS)] = 20
    """m in H = m d + c."""
    buffer: Annotated[int, Range(0, MAX_STEPS)] | None = None
    """c in H = m d + c; None: the reference's (10 for 9-rooms phi1, else 30)."""
    horizon: Annotated[int, Range(1, MAX_STEPS)] | None = None
    """H itself, overriding m d + c."""

    def budgeted(self, env_steps: int) -> RolloutMethodConfig:
        """These settings under a budget of ``env_steps`` (``dirl compare --budget``)."""
        return replace(self, env_steps=env_steps)

    def resolved(self, key: tuple[str, str]) -> RolloutMethodConfig:
        """These settings with every per-task default (None) filled in for the paper task
        ``key`` (world, spec name); a method with such defaults overrides this."""
        return self


@dataclass
class SpectrlConfig(RolloutMethodConfig):
    """``train.spectrl``: the reference's settings (2 x 30 ReLU per monitor state, N 30,
    b 8, nu 0.05, alpha 0.3) as defaults."""

    bound: Annotated[float, Range(0, 1e6, open_lo=True)] | None = None
    """C, the local reward bound; None: the reference's (10 or 9 on the paper's rooms
    tasks), else 10."""
    min_reward: Annotated[float, Range(-1e6, 1e6)] = 0.0
    """C_l, added to the shaped reward of a rollout that ends in a non-final state."""


PAPER_NOISE_STEP: dict[str, tuple[float, float]] = {
    "rooms9": (0.04, 0.3),
    "rooms16-open": (0.03, 0.4),
    "rooms16-blocked": (0.03, 0.4),
}
"""The TLTL reference code's ARS exploration noise nu and step size alpha per world."""


@dataclass
@new_defaults(top=10, hidden=(50, 50))
class TltlConfig(RolloutMethodConfig):
    """``train.tltl``: the reference's settings (2 x 50 ReLU, N 30, b 10; nu 0.04 and
    alpha 0.3 on 9 rooms, 0.03 and 0.4 on 16 rooms) as defaults. Deviation: the reference
    takes sigma_R over all 2N returns; here over the top b's, as ARS V2-t."""

    noise: Annotated[float, Range(0, 1e6, open_lo=True)] | None = None
    """nu; None: the reference's for the world (0.04 on 9 rooms, 0.03 on 16 rooms), else 0.04."""
    step_size: Annotated[float, Range(0, 1e6, open_lo=True)] | None = None
    """alpha; None: the reference's for the world (0.3 on 9 rooms, 0.4 on 16 rooms), else 0.3."""

    def resolved(self, key: tuple[str, str]) -> TltlConfig:
        nu, alpha = PAPER_NOISE_STEP.get(key[0], (0.04, 0.3))
        return replace(
            self,
            noise=nu if self.noise is None else self.noise,
            step_size=alpha if self.step_size is None else self.step_size,
        )
