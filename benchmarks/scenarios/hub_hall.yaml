name: hub_hall
description: >
  The hub benchmark's hall: eight headset wearers walking up and down a 4 m wide, 24 m long hall
  for over a minute (three legs each), while the robot drives between its start and goal.
world:
  corridor: {length: 24.0, width: 4.0, x0: -2.0}
robot:
  start: [0.0, 0.0, 0.0]
  goal: [16.0, 0.0]
pedestrians:
  - {start: [12.0, 1.3], goals: [[-1.0, 1.3], [20.0, 1.3], [-1.0, 1.3], [20.0, 1.3]], speed: 1.2}
  - {start: [14.0, -1.3], goals: [[-1.0, -1.3], [20.0, -1.3], [-1.0, -1.3], [20.0, -1.3]], speed: 1.3}
  - {start: [16.0, 0.5], goals: [[-1.0, 0.5], [20.0, 0.5], [-1.0, 0.5], [20.0, 0.5]], speed: 1.1}
  - {start: [3.0, -0.6], goals: [[20.0, -0.6], [-1.0, -0.6], [20.0, -0.6], [-1.0, -0.6]], speed: 1.0}
  - {start: [18.0, 0.9], goals: [[-1.0, 0.9], [20.0, 0.9], [-1.0, 0.9], [20.0, 0.9]], speed: 1.25}
  - {start: [5.0, 1.5], goals: [[20.0, 1.5], [-1.0, 1.5], [20.0, 1.5], [-1.0, 1.5]], speed: 0.9}
  - {start: [8.0, -1.5], goals: [[20.0, -1.5], [-1.0, -1.5], [20.0, -1.5], [-1.0, -1.5]], speed: 1.1}
  - {start: [10.0, -0.2], goals: [[-1.0, -0.2], [20.0, -0.2], [-1.0, -0.2], [20.0, -0.2]], speed: 1.15}
max_time: 120.0
