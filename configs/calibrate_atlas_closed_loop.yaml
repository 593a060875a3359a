# The chance constraint's calibration with the pretrained ATLAS run and its closed-loop Σ_h(t)
# (issue 16; the calibration measure of issue 8): the paper's corridor, two people, the seeds of
# README's calibration table, so its kf rows compare directly.
#   xrdt calibrate --config configs/calibrate_atlas_closed_loop.yaml --out out/calibrate_atlas --workers 2
scenario: corridor
peds: 2
human_model: social_force
predictors: [atlas]
sigmas: [0.01, 0.05, 0.2]
trials: 10
fit_trials: 10
fit_sigmas: [0.05]
