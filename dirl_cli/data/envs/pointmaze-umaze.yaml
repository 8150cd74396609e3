# gymnasium-robotics' PointMaze U-maze, in YAML alone (docs/environments.md): no Python of
# ours. The maze is 3 x 3 free cells of side 1 around a wall; the ball starts in the
# bottom-left cell (-1, -1). dirl sees (x, y, vx, vy); at(cx, cy) holds within 0.4 of a point.
# Needs the fetch extra: pip install "dirl[fetch]".
kind: gymnasium
name: pointmaze-umaze
description: gymnasium-robotics PointMaze_UMaze-v3, the ball starting in the bottom-left cell
env_id: gymnasium_robotics:PointMaze_UMaze-v3
kwargs: {continuing_task: true, reset_target: false}
reset_options: {reset_cell: [3, 1]}
observation:
  - {key: observation, names: [x, y, vx, vy]}
atoms:
  at:
    params: [cx, cy]
    doc: the ball is within 0.4 of (cx, cy)
    ball: {dims: [x, y], center: [cx, cy], radius: 0.4}
plot: {x: x, y: y}
