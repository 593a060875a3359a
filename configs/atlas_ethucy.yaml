# The H+P variant on ETH/UCY (8 observed / 12 predicted frames at 2.5 Hz, neighbours as the
# social stream: relative position and velocity per neighbour, 4 features).
data: ethucy
ethucy_scene: eth   # the left-out scene; xrdt train --config ... overrides per scene
epochs: 8
patience: 3
batch_size: 64
lr: 1.0e-3
max_train_windows: 8000
max_eval_windows: 2000   # thins validation (the test split is scored whole)
decoder_inputs: free
model:
  d_model: 64
  obs: 8
  pred: 12
  dt: 0.4
  use_social: true
  use_scene: false
  use_gaze: false
  person_features: 4
