# 16-rooms, all doors open (paper, appendix "Case Study: Rooms Environment").
#
# A 4 x 4 grid of 8 x 8 rooms separated by walls 2 thick; room (r, c) is
# [10r, 10r+8] x [10c, 10c+8], row 0 at the bottom. All 24 doors are open; doors are 2
# wide, centred on each wall ([3, 5] from the room's corner). Episodes start uniformly in
# the centre box of room (0, 0). Atomic predicates: reach(row, col) and avoid(row, col),
# about the 2 x 2 centre box of a room. The obstacles are the rooms the paper's specs
# avoid, (1, 0) and (2, 3).
kind: rooms
name: rooms16-open
description: 4 x 4 rooms, every door open; obstacles in rooms (1, 0) and (2, 3)
grid: [4, 4]
blocked_doors: []
start_room: [0, 0]
room_size: 8
wall: 2
door: [3, 5]
obstacles: [[1, 0], [2, 3]]
