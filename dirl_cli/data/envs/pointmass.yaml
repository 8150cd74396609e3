# A point mass on the plane [-5, 5]^2 (docs/environments.md): the worked example of a
# `kind: gymnasium` environment. The env and its predicates are the module
# dirl_cli.examples.pointmass (installed with dirl; in a checkout also examples/pointmass/).
#
# Observation = state = (x, y, vx, vy); action: a force in [-1, 1]^2; top speed 1 per step.
# Episodes start at rest in [-0.5, 0.5]^2. Atomic predicates: near(x, y) (within 0.5),
# away(x, y, r) (farther than r) and slow (speed below 0.2). The env has get_state and
# set_state, so dirl restores states; `restorable: false` in kwargs turns that off
# (dirl then trains in replay mode, see docs/environments.md).
kind: gymnasium
name: pointmass
description: A point mass on a 10 x 10 plane, pushed by a bounded force
env_id: dirl_cli.examples.pointmass:PointMassEnv
kwargs:
  size: 5.0
  friction: 0.5
  accel: 0.5
predicates: dirl_cli.examples.pointmass.predicates
plot: {x: x, y: y}
