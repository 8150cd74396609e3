# phi2, then the top-right room (the bottom-right route is a dead end).
# Paper: appendix "Case Study: Rooms Environment", 9-Rooms phi3.
env: rooms9
spec: (reach(2, 0) or reach(0, 2)); reach(2, 2)
description: "phi2, then the top-right room (the bottom-right route is a dead end)."
train:
  algo: ars
  episodes_per_edge: 30000   # the paper's largest k for 9 rooms: a cap, ARS stops early once an edge is solved
  steps_per_edge: 21         # the paper says 20; its code runs 21 (the obstacle edge needs 20+ steps)
  estimate_episodes: 500
  # step_size 1.0, not the paper's 0.3 (measured: docs/benchmarks.md, "ARS step size");
  # 12 directions, top 6, not the paper's 30 and 15 (docs/benchmarks.md, "Fewer env steps")
  ars: {directions: 12, top: 6, noise: 0.05, step_size: 1.0}
eval:
  episodes: 1000
  horizon: 150
seed: 0
