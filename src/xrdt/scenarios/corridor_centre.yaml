name: corridor_centre
description: >
  The paper's corridor (2.5 m) with people walking down its centre line towards the robot, which
  also starts on the centre line: which side to pass on is ambiguous for both (issue 12,
  negotiation). Next to `corridor`, where people keep to their right and the side is clear.
world:
  corridor: {length: 24.0, width: 2.5, x0: -2.0}
robot:
  start: [0.0, 0.0, 0.0]
  goal: [16.0, 0.0]
pedestrians:
  - {start: [15.0, 0.0], goals: [[-3.0, 0.0]], speed: 1.3}
  - {start: [18.0, 0.05], goals: [[-3.0, 0.05]], speed: 1.2, start_time: 1.0}
randomise: {ped_start: [1.0, 0.1], ped_speed: 0.15, ped_start_time: 0.5, robot_start_y: 0.1}
max_time: 45.0
