name: group
description: Two people walking side by side towards the robot in a 3 m corridor.
world:
  corridor: {length: 24.0, width: 3.0, x0: -2.0}
robot:
  start: [0.0, 0.0, 0.0]
  goal: [16.0, 0.0]
pedestrians:
  - {start: [14.0, 0.62], goals: [[-3.0, 0.62]], speed: 1.2}
  - {start: [14.0, -0.22], goals: [[-3.0, -0.22]], speed: 1.2}
randomise: {ped_start: [0.5, 0.1], ped_speed: 0.05, robot_start_y: 0.1}
max_time: 45.0
