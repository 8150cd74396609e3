env: cartpole
spec: (left_of(-0.3) ensuring upright(0.1)); (right_of(0.3) ensuring upright(0.1)); (left_of(-0.3) ensuring upright(0.1))
