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
eval:
  episodes: 1000
  horizon: 200
seed: 0
