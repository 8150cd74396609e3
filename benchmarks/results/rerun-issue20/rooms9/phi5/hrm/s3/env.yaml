# 9-rooms (paper, Fig. 1 and appendix "Case Study: Rooms Environment").
#
# A 3 x 3 grid of 8 x 8 rooms separated by walls 2 thick; room (r, c) is
# [10r, 10r+8] x [10c, 10c+8], row 0 at the bottom. Doors are 2 wide, centred on each
# wall ([3, 5] from the room's corner). Episodes start uniformly in the centre box of
# room (0, 0). Atomic predicates: reach(row, col) and avoid(row, col), about the 2 x 2
# centre box of a room. The red obstacle of the paper's figure is the centre of (1, 0).
kind: rooms
name: rooms9
description: 3 x 3 rooms with three closed doors; obstacle in the middle-left room
grid: [3, 3]
blocked_doors:
  - [[0, 1], [1, 1]]
  - [[0, 2], [1, 2]]
  - [[1, 1], [2, 1]]
start_room: [0, 0]
room_size: 8
wall: 2
door: [3, 5]
obstacles: [[1, 0]]
