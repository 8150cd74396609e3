# 16-rooms, some doors open (paper, appendix "Case Study: Rooms Environment").
#
# A 4 x 4 grid of 8 x 8 rooms separated by walls 2 thick; room (r, c) is
# [10r, 10r+8] x [10c, 10c+8], row 0 at the bottom. Four doors are closed (the original's
# layout at commit 79e1388; an earlier commit also closed (1, 1)-(2, 1)); doors are 2
# wide, centred on each wall ([3, 5] from the room's corner). Episodes start uniformly in
# the centre box of room (0, 0). Atomic predicates: reach(row, col) and avoid(row, col),
# about the 2 x 2 centre box of a room. The obstacles are the rooms the paper's specs
# avoid, (1, 0) and (2, 3).
kind: rooms
name: rooms16-blocked
description: 4 x 4 rooms with four closed doors; obstacles in rooms (1, 0) and (2, 3)
grid: [4, 4]
blocked_doors:
  - [[0, 1], [1, 1]]
  - [[0, 2], [1, 2]]
  - [[1, 3], [2, 3]]
  - [[2, 2], [3, 2]]
start_room: [0, 0]
room_size: 8
wall: 2
door: [3, 5]
obstacles: [[1, 0], [2, 3]]
