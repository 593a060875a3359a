name: room
description: >
  An 8 m x 6 m room with a table and a pillar; people cross it between the entrance on the left
  and the far corners, round the table (each straight leg clears the furniture by more than a
  person's radius, and no goal lies under the robot where it starts, just inside the entrance);
  closed doors on the side walls.
world:
  polygons:
    - [[-0.2, -3.2], [8.2, -3.2], [8.2, -3.0], [-0.2, -3.0]]
    - [[-0.2, 3.0], [8.2, 3.0], [8.2, 3.2], [-0.2, 3.2]]
    - [[8.0, -3.0], [8.2, -3.0], [8.2, 3.0], [8.0, 3.0]]
    - [[-0.2, -3.0], [0.0, -3.0], [0.0, -0.8], [-0.2, -0.8]]
    - [[-0.2, 0.8], [0.0, 0.8], [0.0, 3.0], [-0.2, 3.0]]
    - [[3.0, -0.6], [4.6, -0.6], [4.6, 0.4], [3.0, 0.4]]
    - [[6.0, 1.4], [6.4, 1.4], [6.4, 1.8], [6.0, 1.8]]
  doors:
    - [[2.0, 2.999], [3.0, 2.999]]
    - [[5.5, -2.999], [6.5, -2.999]]
    - [[7.999, 0.5], [7.999, -0.5]]
robot:
  start: [0.8, 0.0, 0.0]
  goal: [7.0, -2.0]
pedestrians:
  - {start: [-1.5, 0.0], goals: [[1.4, 0.9], [2.5, 1.8], [7.0, 2.2]], speed: 1.2}
  - {start: [7.0, -2.2], goals: [[5.0, -1.5], [2.5, -1.3], [1.3, -0.9], [-2.0, 0.3]], speed: 1.1, start_time: 1.0}
  - {start: [6.9, 2.35], goals: [[6.9, 1.0], [2.5, 0.9], [2.2, -1.5], [1.0, -2.3]], speed: 1.0, start_time: 2.0}
randomise: {ped_start: [0.3, 0.3], ped_speed: 0.15, ped_start_time: 0.5}
max_time: 30.0
