env: umaze-walls
spec: at(0, 1)
train: {ars: {step_size: 1.0}}
