name: doorway
description: >
  Stress test for walls (issue 12): two 5 m-wide halls joined by a 1.6 m doorway in a 0.2 m wall
  at x = 6; the robot crosses from the left hall to the right one while four people come through
  the doorway the other way or cross the right hall.
world:
  polygons:
    - [[-1.2, -2.7], [14.2, -2.7], [14.2, -2.5], [-1.2, -2.5]]
    - [[-1.2, 2.5], [14.2, 2.5], [14.2, 2.7], [-1.2, 2.7]]
    - [[-1.2, -2.5], [-1.0, -2.5], [-1.0, 2.5], [-1.2, 2.5]]
    - [[14.0, -2.5], [14.2, -2.5], [14.2, 2.5], [14.0, 2.5]]
    - [[5.9, -2.5], [6.1, -2.5], [6.1, -0.8], [5.9, -0.8]]
    - [[5.9, 0.8], [6.1, 0.8], [6.1, 2.5], [5.9, 2.5]]
robot:
  start: [1.0, -1.0, 0.0]
  goal: [12.0, 0.5]
pedestrians:
  - {start: [11.0, 0.2], goals: [[7.0, 0.0], [5.0, 0.0], [0.5, 1.5]], speed: 1.2}
  - {start: [12.5, -1.5], goals: [[7.0, -0.2], [5.0, -0.2], [0.0, -1.8]], speed: 1.1, start_time: 1.5}
  - {start: [9.0, 1.6], goals: [[9.0, -1.6]], speed: 1.0, start_time: 2.0}
  - {start: [13.0, 1.5], goals: [[7.0, 0.3], [5.0, 0.3], [0.0, 0.5]], speed: 1.3, start_time: 4.0}
randomise: {ped_start: [0.3, 0.3], ped_speed: 0.1, ped_start_time: 0.5, robot_start_y: 0.1}
max_time: 50.0
