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
eval:
  episodes: 1000
  horizon: 200
seed: 0
