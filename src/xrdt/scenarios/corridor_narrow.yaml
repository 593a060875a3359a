name: corridor_narrow
description: >
  Stress test for walls (issue 12): a 2.0 m corridor (0.5 m narrower than the paper's), two people
  walking towards the robot. The robot (1.0 m across) and one person (0.6 m) fit side by side with
  0.4 m to spare; passing both at once does not fit, so the robot has to wait or give way without
  touching a wall.
world:
  corridor: {length: 24.0, width: 2.0, x0: -2.0}
robot:
  start: [0.0, 0.0, 0.0]
  goal: [16.0, 0.0]
pedestrians:
  - {start: [15.0, 0.4], goals: [[-3.0, 0.4]], speed: 1.3}
  - {start: [17.5, 0.35], goals: [[-3.0, 0.35]], speed: 1.2, start_time: 1.0}
randomise: {ped_start: [1.0, 0.1], ped_speed: 0.15, ped_start_time: 0.5, robot_start_y: 0.05}
max_time: 60.0
