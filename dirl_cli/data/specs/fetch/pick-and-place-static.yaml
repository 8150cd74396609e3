# PickAndPlaceStatic (paper, appendix "Case Study: Fetch Environment"): as PickAndPlace,
# but the block goes to a fixed point above a corner of the table (envs/fetch.yaml).
env: fetch
spec: NearObj; HoldingObj; LiftedObj; ObjAt(above_corner1)
description: "Pick the block and hold it above corner 1 of the table."
train:
  algo: td3
  episodes_per_edge: 4000
  steps_per_edge: 40
  estimate_episodes: 1000
  # The reward-machine baselines (--method qrm | crm | hrm) at the reference code's Fetch
  # settings: its budget, gamma 0.95, 50 gradient steps every 100 env steps,
  # progress edges paying 50; episodes of 40 d + 30 steps, as every method's here.
  qrm: &rm {env_steps: 220000, eval_every: 20000, gamma: 0.95, train_every: 100,
            progress_reward: 50, horizon_per_target: 40}
  crm: *rm
  hrm: {<<: *rm, controller_gamma: 0.95}
eval:
  episodes: 1000
  horizon: 200
seed: 0
