# A resumable sweep (experiments/sweep.py): every combination of the grid's values is a cell,
# run over the same `trials` seeded trials; finished cells are skipped on restart.
#   xrdt sweep configs/sweep_example.yaml --out out/sweep
#   xrdt sweep configs/sweep_example.yaml --out out/sweep --executor ray --address HOST:PORT
grid:
  scenario: [corridor, corridor_narrow]
  method: [vanilla, ha-mppi, ha-mppi-xr]
  human_model: [social_force, orca]
  peds: [2]
  sigma: [0.05]          # the planners' risk.sigma
  samples: [1024]        # K of the MPPI planners (DRA-MPPI keeps its authors' 400)
  predictor: [kf]        # HA-MPPI's live predictor: kf, kf-own or atlas (+ atlas_run)
trials: 10
seed: 0
robot: husky
planner: {}              # MPPIConfig settings of every MPPI planner
record: []               # [calibration]: the chance constraint's counted-safe triples per trial
