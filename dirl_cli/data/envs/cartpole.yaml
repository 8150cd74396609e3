# gymnasium's CartPole-v1 in YAML alone (docs/environments.md): Discrete actions (push the
# cart left or right), the state restored through the unwrapped env's `state` attribute.
# dirl sees (x, x_dot, theta, theta_dot); the env ends an episode once |theta| > 0.21 or
# |x| > 2.4. No `train:`: the kind's defaults, the time scale from CartPole-v1's own limit.
kind: gymnasium
name: cartpole
description: gymnasium CartPole-v1, Discrete actions, a cart that must keep its pole upright
env_id: CartPole-v1
state: attributes
state_attributes: [state]
observation:
  - {names: [x, x_dot, theta, theta_dot]}
atoms:
  right_of:
    params: [p]
    doc: the cart is right of x = p
    halfspace: {dims: [x], normal: [1], offset: p}
  left_of:
    params: [p]
    doc: the cart is left of x = p
    halfspace: {dims: [x], normal: [-1], offset: -p}
  upright:
    params: [a]
    doc: the pole is within a radians of upright
    box: {dims: [theta], low: [-a], high: [a]}
plot: {x: x, y: theta}
