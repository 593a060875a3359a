# The isotonic recalibration with enough events to place it (issue 12): the doorway crossing of
# calibrate_doorway_meet.yaml, Kalman filter with Σ_h, fitted on 50 held-out episodes per nominal
# σ' (150 in all; 10 fit episodes saw 3 events, too few to place the map), evaluated on 20.
#   xrdt calibrate --config configs/calibrate_doorway_isotonic.yaml --out out/calibrate_isotonic
scenario: doorway_meet
peds: 2
human_model: social_force
predictors: [kf]
sigmas: [0.01, 0.05, 0.2]
trials: 20
fit_trials: 50
fit_sigma: 0.2
fit_sigmas: [0.05, 0.2, 0.5]
