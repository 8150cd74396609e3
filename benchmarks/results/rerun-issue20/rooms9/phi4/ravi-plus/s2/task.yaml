# resolved from /work/wt/integ/dirl_cli/data/specs/rooms9/phi4.yaml by dirl; `dirl train --resume` reads this file
name: rooms9-phi4
env: env.yaml
spec: reach(2, 0) ensuring avoid(1, 0)
train:
  method: ravi-plus
  algo: ars
  episodes_per_edge: 30000
  steps_per_edge: 21
  estimate_episodes: 500
  violation_penalty: 0.0
  edge_retries: 2
  route_reward: true
  ravi-plus:
    variant: strengthened
    outer_iterations: 10000
    option_episodes: 12000
    smdp_rollouts: 50
    sample_rollouts: 200
    region_samples: 200
    eval_episodes: 50
    gamma: 0.99
    bonus: 10.0
    vi_sweeps: 500
    warm_start: true
    env_steps: 181561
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
  horizon: 150
seed: 2
