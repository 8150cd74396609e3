# issue 22 (3): a turning two-door move, (0, 1) -> (1, 0)
env: rooms16-open
spec: "reach(0, 1); reach(1, 0); reach(2, 0)"
seed: 0
