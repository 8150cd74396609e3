# gymnasium-robotics' PointMaze Medium (8 x 8 cells of side 1, 1 a wall), as issue 27
# brought it: the observation's (x, y, vx, vy), at(cx, cy) within 0.4 of a point, and the
# maze's walls from the env's own maze_map. The ball starts in the top-left free cell
# (-2.5, 2.5) (the issue's waypoints begin there).
kind: gymnasium
env_id: gymnasium_robotics:PointMaze_Medium-v3
kwargs: {continuing_task: true, reset_target: false}
reset_options: {reset_cell: [1, 1]}
observation:
  - {key: observation, names: [x, y, vx, vy]}
atoms:
  at: {params: [cx, cy], ball: {dims: [x, y], center: [cx, cy], radius: 0.4}}
walls: {dims: [x, y], maze: env}
plot: {x: x, y: y}
