# gymnasium's MountainCar-v0 in YAML alone (docs/environments.md): Discrete actions (push
# left, none, right; dirl's policy scores the three and takes the best), the state restored
# through the unwrapped env's `state` attribute. dirl sees (x, v); the flag is at x = 0.5.
kind: gymnasium
name: mountaincar
description: gymnasium MountainCar-v0, Discrete actions, a car swinging up to the flag
env_id: MountainCar-v0
state: attributes
state_attributes: [state]
observation:
  - {names: [x, v]}
atoms:
  right_of:
    params: [p]
    doc: the car is right of x = p
    halfspace: {dims: [x], normal: [1], offset: p}
  left_of:
    params: [p]
    doc: the car is left of x = p
    halfspace: {dims: [x], normal: [-1], offset: -p}
plot: {x: x, y: v}
