env: cartpole
spec: right_of(1.0) ensuring upright(0.1)
