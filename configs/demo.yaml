# The default `xrdt demo` (README, "Demo"):   xrdt demo --config configs/demo.yaml --out out
# Every field of xrdt.experiments.config.DemoConfig; omitted ones keep their defaults.
method: ha-mppi           # planner (xrdt demo --help lists them)
scenario: corridor
peds: 2
plan_aware: true          # people see the robot's plan (w/ XR-DT)
human_model: social_force # or orca
robot: husky              # husky (v in [-0.5, 1] m/s) or husky-forward (the paper's v in [0, 1])
predictor: kf             # kf (Kalman + measured Σ_h) or atlas (+ atlas_run)
seed: 0                   # the figure's seed; seeds seed .. seed+seeds-1 give the distribution
seeds: 10
samples: 1024             # K
device: cpu
animate: true
planner: {}               # MPPIConfig settings, e.g. {cost_params: {pedestrian: {margin: 0.5}}}
episode:
  sim_dt: 0.02                    # s, the world's step (the planner runs at 10 Hz)
  actuation_noise: [0.02, 0.05]   # std of applied v (m/s) and omega (rad/s)
  observation_noise: 0.03         # std of observed positions, m
  history: 2.0                    # s of tracking before the robot moves
