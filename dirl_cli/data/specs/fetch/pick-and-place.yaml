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
eval:
  episodes: 1000
  horizon: 200
seed: 0
