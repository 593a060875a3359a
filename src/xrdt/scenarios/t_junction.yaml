name: t_junction
description: >
  A person crosses the robot's path from a side corridor at a T junction. The robot's goal lies
  3 m short of where the first person stops at the corridor's end (it was 1 m from it, within
  the robot's safety radius plus its margin, and every chance-constrained planner waited there
  until the timeout).
world:
  polygons:
    - [[-2.0, 1.25], [6.0, 1.25], [6.0, 1.45], [-2.0, 1.45]]
    - [[9.0, 1.25], [18.0, 1.25], [18.0, 1.45], [9.0, 1.45]]
    - [[-2.0, -1.45], [18.0, -1.45], [18.0, -1.25], [-2.0, -1.25]]
    - [[5.8, 1.25], [6.0, 1.25], [6.0, 8.0], [5.8, 8.0]]
    - [[9.0, 1.25], [9.2, 1.25], [9.2, 8.0], [9.0, 8.0]]
robot:
  start: [0.0, 0.0, 0.0]
  goal: [13.0, 0.0]
pedestrians:
  - {start: [7.5, 7.0], goals: [[7.5, 0.0], [16.0, 0.3]], speed: 1.2}
  - {start: [7.2, 8.5], goals: [[7.2, 0.0], [-2.5, -0.3]], speed: 1.1, start_time: 1.5}
randomise: {ped_start: [0.2, 0.8], ped_speed: 0.15, ped_start_time: 0.5, robot_start_y: 0.1}
max_time: 40.0
