env: umaze-walls
spec: at(-1, 1)
