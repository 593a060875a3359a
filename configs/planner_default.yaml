# MPPIConfig with every default spelled out (xrdt.planning.config; shared/PAPER.md says which
# are the paper's). Load with MPPIConfig.from_file('configs/planner_default.yaml').
planner:
  num_samples: 1024
  horizon: 40
  dt: 0.1
  temperature: 1.0
  noise_std:
  - 0.3
  - 0.6
  iterations: 1
  arc_samples: 18
  max_arc_turn: 3.141592653589793
  turn_samples: 8
  hold_samples: 6
  steer_offsets:
  - 0.05
  - 0.1
  - 0.2
  - 0.4
  guide_samples: 2
  guide_delays:
  - 1.0
  - 2.0
  sg_window: 9
  sg_order: 2
  u_init:
  - 0.0
  - 0.0
  robot_radius: 0.5
  human_radius: 0.3
  sdf_resolution: 0.02
  costs:
  - goal
  - control
  - preference
  - pedestrian
  - obstacle
  - lane
  cost_params:
    goal:
      weight: 1.0
      terminal_weight: 10.0
      yaw_weight: 20.0
      geodesic: true
    control:
      effort_v: 0.0
      effort_omega: 0.05
      smoothness: 0.5
    preference:
      speed: 0.0
      preferred_speed: 1.0
      heading: 0.2
      reverse: 2.0
      spin: 2.0
      spin_speed: 0.5
      waiting_spin: 10.0
      geodesic: true
    pedestrian:
      weight: 50.0
      margin: 0.3
      collision: 1000.0
    obstacle:
      weight: 20.0
      margin: 0.3
      collision: 1000.0
      hard: true
      hard_margin: null
      hard_horizon: null
      actuation_noise:
      - 0.02
      - 0.05
    lane:
      weight: 10.0
      gap: 0.1
      reach: 1.5
      near: 8.0
      cross: 2.5
      along: 45.0
      width: 5.5
      span: 2.0
      side: right
      fade: 3.0
  risk:
    evaluator: analytic
    sigma: 0.05
    mc_samples: 1000
    density_samples: 20000
    penalty: 1000.0
    constraint_horizon: null
    fallback_horizon: 1.5
    passive_safety: true
    passive_retreat: true
    rest_speed: 0.05
    soft_weight: 100.0
    hard_weight: 1000.0
  passages:
    enabled: true
    clearance: 0.2
    back: 2.0
    side: null
    reach: 6.0
    settle: 2.0
    hold: 0.5
  dtype: float32
