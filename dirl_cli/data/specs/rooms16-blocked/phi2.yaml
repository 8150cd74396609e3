# One segment: from (0, 0) to (2, 2) through (2, 0) or (0, 2).
# Paper: appendix "Case Study: Rooms Environment", 16-Rooms (some doors open) phi2; its graph has 4 edges.
env: rooms16-blocked
spec: |
  ((reach(2, 0) ensuring avoid(1, 0)) or reach(0, 2));
  reach(2, 2)
description: "One segment: from (0, 0) to (2, 2) through (2, 0) or (0, 2)."
train:
  algo: ars
  episodes_per_edge: 30000   # ARS stops early once an edge is solved
  steps_per_edge: 21
  estimate_episodes: 500
  # step_size 1.0, not the paper's 0.3 (measured: docs/benchmarks.md, "ARS step size");
  # 12 directions, top 6, not the paper's 30 and 15 (docs/benchmarks.md, "Fewer env steps")
  ars: {directions: 12, top: 6, noise: 0.05, step_size: 1.0}
eval:
  episodes: 1000
  horizon: 180
seed: 0
