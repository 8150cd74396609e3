# PickAndPlace (paper, appendix "Case Study: Fetch Environment"): move the gripper above
# the block, grasp it, lift it, and carry it to the episode's random goal.
env: fetch
spec: NearObj; HoldingObj; LiftedObj; ObjAt(goal)
description: "Pick the block and place it at the random goal."
train:
  algo: td3
  episodes_per_edge: 4000    # the paper's largest k (1000, 2000, 4000)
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
