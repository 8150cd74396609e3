# CartPole (envs/cartpole.yaml): drive the cart right of x = 0.5, then left of x = -0.5,
# the pole within 0.15 rad of upright all the way (the env itself allows 0.21).
env: cartpole
spec: (right_of(0.5) ensuring upright(0.15)); (left_of(-0.5) ensuring upright(0.15))
