name: corridor_crowd
description: >
  Stress test for walls (issue 12): the paper's 2.5 m corridor with five people, three walking
  towards the robot and two the same way as it, slower.
world:
  corridor: {length: 26.0, width: 2.5, x0: -2.0}
robot:
  start: [0.0, 0.0, 0.0]
  goal: [18.0, 0.0]
pedestrians:
  - {start: [14.0, 0.6], goals: [[-3.0, 0.6]], speed: 1.3}
  - {start: [16.5, -0.5], goals: [[-3.0, -0.5]], speed: 1.2, start_time: 1.0}
  - {start: [19.0, 0.5], goals: [[-3.0, 0.5]], speed: 1.1, start_time: 2.5}
  - {start: [3.0, -0.6], goals: [[24.0, -0.6]], speed: 0.8}
  - {start: [5.0, 0.6], goals: [[24.0, 0.6]], speed: 0.7, start_time: 0.5}
randomise: {ped_start: [0.8, 0.1], ped_speed: 0.1, ped_start_time: 0.5, robot_start_y: 0.1}
max_time: 70.0
