# PickAndPlaceChoice (paper, appendix "Case Study: Fetch Environment"): after lifting the
# block, put it down at one of two corners, each approached from above. corner2's region
# is much smaller (eps 0.01, envs/fetch.yaml), so planning should prefer corner 1.
env: fetch
spec: |
  NearObj; HoldingObj; LiftedObj;
  ((ObjAt(above_corner1); ObjAt(corner1)) or (ObjAt(above_corner2); ObjAt(corner2)))
description: "Pick the block and place it at one of two corners."
train:
  algo: td3
  episodes_per_edge: 4000
  steps_per_edge: 40
  estimate_episodes: 1000
  # The reward-machine baselines (--method qrm | crm | hrm) at the reference code's Fetch
  # settings: its budget, gamma 0.95, 50 gradient steps every 100 env steps,
  # progress edges paying 50; episodes of 40 d + 30 steps, as every method's here. The
  # replay buffer holds the whole budget (CRM keeps 7 copies of each step, HRM 11: a 10^6
  # buffer would be above dirl's 2 GiB bound for one array).
  qrm: &rm {env_steps: 420000, eval_every: 20000, gamma: 0.95, train_every: 100,
            progress_reward: 50, horizon_per_target: 40, buffer_size: 420000}
  crm: *rm
  hrm: {<<: *rm, controller_gamma: 0.95}
eval:
  episodes: 1000
  horizon: 200
seed: 0
