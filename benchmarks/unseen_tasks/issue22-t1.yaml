# issue 22 (1): the give-up rule lost seed 0
env: rooms9
spec: "(reach(0, 2); reach(0, 0); reach(2, 0); reach(2, 2)) ensuring avoid(1, 0)"
seed: 0
