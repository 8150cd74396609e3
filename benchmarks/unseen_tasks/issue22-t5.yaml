# issue 22 (5): the defaults-only obstacle task whose edge plateaued
env: rooms9
spec: "reach(0, 2); reach(0, 0); (reach(2, 0) ensuring avoid(1, 0)); reach(2, 2)"
seed: 0
