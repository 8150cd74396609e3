# resolved from /work/wt/integ/dirl_cli/data/specs/rooms16-blocked/phi5.yaml by dirl; `dirl train --resume` reads this file
name: rooms16-blocked-phi5
env: env.yaml
spec: '((reach(2, 0) ensuring avoid(1, 0)) or reach(0, 2));

  reach(2, 2);

  ((reach(2, 1) or reach(3, 2)); reach(3, 1));

  ((reach(1, 1) or reach(3, 3)); (reach(1, 3) ensuring avoid(2, 3)));

  ((reach(1, 1) or reach(0, 3)); reach(0, 1))'
train:
  method: spectrl
  algo: ars
  episodes_per_edge: 30000
  steps_per_edge: 21
  estimate_episodes: 500
  violation_penalty: 0.0
  edge_retries: 2
  route_reward: true
  spectrl:
    directions: 30
    top: 8
    noise: 0.05
    step_size: 0.3
    hidden:
    - 30
    - 30
    iterations: null
    eval_every: 10
    eval_episodes: 100
    stop_success: null
    min_std: 1.0e-06
    env_steps: 1137232
    edge_horizon: 20
    buffer: null
    horizon: null
    bound: null
    min_reward: 0.0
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
seed: 1
