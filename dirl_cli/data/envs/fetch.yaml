# Fetch pick-and-place (paper, appendix "Case Study: Fetch Environment").
#
# The world is gymnasium-robotics FetchPickAndPlace-v4 (mujoco < 3.12); dirl disables its
# 50-step time limit and applies its own edge horizons. Atomic predicates:
# NearObj, HoldingObj, LiftedObj, ObjAt(goal) for the episode's random goal, and
# ObjAt(name) for each fixed goal below (tolerance 0.05 m unless goal_eps says otherwise).
# Coordinates are MuJoCo world coordinates in metres; the block rests at z ~ 0.425.
kind: fetch
name: fetch
description: Fetch arm picking a block and placing it at the random goal or at fixed points
gym_id: FetchPickAndPlace-v4
goals:
  above_corner1: [1.15, 1.0, 0.5]
  above_corner2: [1.45, 1.0, 0.5]
  corner1: [1.15, 1.0, 0.425]
  corner2: [1.50, 1.05, 0.425]
goal_eps:
  corner2: 0.01
