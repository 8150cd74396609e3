# resolved from /work/wt/integ/dirl_cli/data/specs/rooms16-blocked/phi1.yaml by dirl; `dirl train --resume` reads this file
name: rooms16-blocked-phi1
env: env.yaml
spec: (reach(2, 0) ensuring avoid(1, 0)) or reach(0, 2)
train:
  method: crm
  algo: ars
  episodes_per_edge: 30000
  steps_per_edge: 21
  estimate_episodes: 500
  violation_penalty: 0.0
  edge_retries: 2
  route_reward: true
  crm:
    gamma: 0.99
    actor_lr: 0.0001
    critic_lr: 0.001
    tau: 0.01
    buffer_size: 1000000
    train_every: 120
    gradient_steps: 50
    batch_size: 100
    exploration_noise: 0.2
    hidden:
    - 30
    - 30
    learning_starts: 1000
    policy_noise: 0.2
    noise_clip: 0.5
    policy_delay: 2
    normalize_obs: true
    obs_std_floor: 0.01
    env_steps: 204971
    horizon_per_target: 20
    horizon_extra: 30
    eval_every: 13665
    eval_episodes: 50
    progress_reward: 1.0
    violation_penalty: null
    loop_reward_bound: null
  ars:
    directions: 30
    top: 15
    noise: 0.05
    step_size: 1.0
    hidden:
    - 30
    - 30
    stop_success: 0.995
    check_trigger: 0.2
    check_every: 5
    check_episodes: 500
    check_passes: 1
    min_std: 1.0e-06
    giveup_window: 40
    giveup_gain: 0.005
    plateau_window: 80
    plateau_noise: 3.0
    plateau_gain: 0.2
    plateau_floor: 0.5
eval:
  episodes: 1000
  horizon: 180
seed: 4
