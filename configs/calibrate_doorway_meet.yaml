# The chance constraint's calibration where events happen (issue 12): a crossing at a 1.6 m
# doorway, two people through its centre the other way (experiments/calibrate.py).
# In the paper's corridor no counted-safe triple ever saw the person within the safety radius,
# so the reliability diagram there only bounds the model from above.
#   xrdt calibrate --config configs/calibrate_doorway_meet.yaml --out out/calibrate_doorway
scenario: doorway_meet
peds: 2
human_model: social_force
predictors: [kf, kf-own]
sigmas: [0.01, 0.05, 0.1, 0.2]
trials: 10
fit_trials: 10
