# resolved from /work/wt/integ/dirl_cli/data/specs/rooms9/phi3.yaml by dirl; `dirl train --resume` reads this file
name: rooms9-phi3
env: env.yaml
spec: (reach(2, 0) or reach(0, 2)); reach(2, 2)
train:
  method: dirl
  algo: ars
  episodes_per_edge: 30000
  steps_per_edge: 21
  estimate_episodes: 500
  violation_penalty: 0.0
  edge_retries: 2
  route_reward: true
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
seed: 1
