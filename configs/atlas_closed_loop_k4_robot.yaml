# configs/atlas_closed_loop_k4.yaml plus the robot stream R (model.use_robot, ours: the robot's
# pose relative to the wearer, from the sessions' /robot/odometry; the twin's odometry live), to
# ablate R against that config (README "The robot's pose as a fifth stream"):
#   xrdt train --data out/data/sessions_robot --config configs/atlas_closed_loop_k4_robot.yaml --out out/atlas64_k4_robot
epochs: 12
patience: 4
batch_size: 64
lr: 1.0e-3
stride: 5
eval_stride: 10
decoder_inputs: free
model:
  d_model: 64
  heads: 8
  encoder_layers: 3
  decoder_layers: 3
  residual_output: position
  frames_per_token: 4
  use_robot: true
threads: 1
