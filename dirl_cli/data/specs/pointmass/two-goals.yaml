# Reach one of two goals while keeping clear of a pit, then the far corner.
# The worked example of docs/environments.md (env: envs/pointmass.yaml).
env: pointmass
spec: ((near(3, 0) or near(0, -3)) ensuring pit_free); near(3, 3)
predicates:
  pit_free: away(1.5, 1.5, 1)    # a disc of radius 1 between the start and the corner
description: "Reach (3, 0) or (0, -3) avoiding the pit, then (3, 3)."
eval:
  episodes: 1000
  horizon: 60
seed: 0
