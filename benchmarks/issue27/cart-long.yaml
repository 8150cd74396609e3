env: cartpole
spec: (right_of(1.5) ensuring upright(0.15)); (left_of(0) ensuring upright(0.15))
