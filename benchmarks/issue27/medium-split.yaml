# medium-issue's two edges split where the walls' RouteLength puts their waypoints
# (`MazeRoutes.waypoints` at the edge's start states: the route's turns, each leg a
# straight run kept 0.2 cell clear of the walls), written out as the task the edge
# refinement will train.
env: medium
spec: >-
  at(-1.5, 0.5); at(0.5, 0.5); at(0.5, -0.5); at(2.5, -0.5); at(2.5, -2.5);
  at(2.5, -0.5); at(0.5, -0.5); at(-0.5, -2.5); at(-2.5, -2.5); at(-2.5, -1.5)
