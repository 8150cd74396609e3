# MountainCar (envs/mountaincar.yaml): the engine is too weak to drive up to the flag, so
# the spec says how to swing: left up the slope, right, further left, then to the flag.
env: mountaincar
spec: left_of(-0.65); right_of(-0.25); left_of(-1.0); right_of(0.5)
