# issue 22 (2): an obstacle edge sideways (left to right round the centre of (0, 1))
env: rooms16-blocked
spec: "(reach(0, 2) ensuring avoid(0, 1)); reach(0, 0); reach(1, 1)"
seed: 0
