name: doorway_meet
description: >
  A crossing at a doorway (issue 12, negotiation): two 5 m-wide halls joined by a 1.6 m doorway
  in a 0.2 m wall at x = 6. The robot crosses from the left hall to the right one while two people
  come through the doorway's centre the other way. Robot (1.0 m) and person (0.6 m) do not fit
  through the doorway side by side: someone has to give way, and on which side to pass after it
  is ambiguous.
world:
  polygons:
    - [[-1.2, -2.7], [14.2, -2.7], [14.2, -2.5], [-1.2, -2.5]]
    - [[-1.2, 2.5], [14.2, 2.5], [14.2, 2.7], [-1.2, 2.7]]
    - [[-1.2, -2.5], [-1.0, -2.5], [-1.0, 2.5], [-1.2, 2.5]]
    - [[14.0, -2.5], [14.2, -2.5], [14.2, 2.5], [14.0, 2.5]]
    - [[5.9, -2.5], [6.1, -2.5], [6.1, -0.8], [5.9, -0.8]]
    - [[5.9, 0.8], [6.1, 0.8], [6.1, 2.5], [5.9, 2.5]]
robot:
  start: [1.0, 0.0, 0.0]
  goal: [12.0, 0.0]
pedestrians:
  - {start: [11.5, 0.0], goals: [[7.0, 0.0], [5.0, 0.0], [0.0, 0.0]], speed: 1.2}
  - {start: [13.0, 0.3], goals: [[7.0, 0.0], [5.0, 0.0], [0.0, 0.3]], speed: 1.1, start_time: 2.5}
randomise: {ped_start: [0.3, 0.2], ped_speed: 0.1, ped_start_time: 0.5, robot_start_y: 0.1}
max_time: 50.0
