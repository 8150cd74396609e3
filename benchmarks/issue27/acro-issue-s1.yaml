env: acrobot
spec: elbow_above(0.5); (elbow_below(-0.8) & slow(1.0))
train: {ars: {step_size: 1.0}}
