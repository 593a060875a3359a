# The paper's Table II in simulation (README, "Simulated Table II"):
#   xrdt bench --config configs/bench_table2.yaml --out out/table2
scenario: corridor
peds: [1, 2]
trials: 30
methods: [all]            # sh-mpc, vanilla, dra-mppi, ha-mppi, ha-mppi-xr
human_model: social_force # or orca
robot: husky              # husky (v in [-0.5, 1] m/s) or husky-forward (the paper's v in [0, 1])
predictor: kf             # HA-MPPI's predictor: kf (Kalman + measured Σ_h) or atlas (+ atlas_run)
seed: 0
samples: 1024             # K of the MPPI planners (DRA-MPPI runs its authors' K = 400)
planner: {}               # MPPIConfig settings of every MPPI planner, e.g. {risk: {sigma: 0.1}}
episode:
  sim_dt: 0.02                    # s, the world's step (planners run at 10 Hz)
  actuation_noise: [0.02, 0.05]   # std of applied v (m/s) and omega (rad/s)
  observation_noise: 0.03         # std of observed positions, m
  history: 2.0                    # s of tracking before the robot moves
