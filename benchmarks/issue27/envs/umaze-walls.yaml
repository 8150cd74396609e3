kind: gymnasium
env_id: gymnasium_robotics:PointMaze_UMaze-v3
kwargs: {continuing_task: true, reset_target: false}
reset_options: {reset_cell: [3, 1]}
observation:
  - {key: observation, names: [x, y, vx, vy]}
atoms:
  at: {params: [cx, cy], ball: {dims: [x, y], center: [cx, cy], radius: 0.4}}
walls: {dims: [x, y], maze: env, route: true}
plot: {x: x, y: y}
