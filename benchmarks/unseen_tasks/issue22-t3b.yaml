# issue 22 (3): a turning two-door move, (1, 0) -> (1, 1) -> (2, 2)
env: rooms16-blocked
spec: "reach(1, 0); reach(1, 1); reach(2, 2)"
seed: 0
