env: cartpole
spec: right_of(0.5) ensuring upright(0.05)
