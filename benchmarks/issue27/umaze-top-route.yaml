env: umaze-walls
spec: at(0, 1)
