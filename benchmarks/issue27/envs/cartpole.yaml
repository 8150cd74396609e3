kind: gymnasium
env_id: CartPole-v1
state: attributes
state_attributes: [state]
observation:
  - {names: [x, x_dot, theta, theta_dot]}
atoms:
  right_of: {params: [p], halfspace: {dims: [x], normal: [1], offset: p}}
  left_of: {params: [p], halfspace: {dims: [x], normal: [-1], offset: -p}}
  upright: {params: [a], box: {dims: [theta], low: [-a], high: [a]}}
