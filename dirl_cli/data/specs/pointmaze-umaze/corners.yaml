# PointMaze U-maze (envs/pointmaze-umaze.yaml): from the bottom-left cell round the U
# through its three other corners, then back the same way to the start.
env: pointmaze-umaze
spec: at(1, -1); at(1, 1); at(-1, 1); at(1, 1); at(1, -1); at(-1, -1)
