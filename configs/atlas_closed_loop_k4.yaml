# configs/atlas_closed_loop.yaml (the shipped model's recipe) with the decoder emitting 4 frames
# per call (model.frames_per_token: 10 decoder calls for the 40 frames instead of 40), the CPU
# speed route of README "Fewer decoder calls":
#   xrdt train --data out/data/sessions_robot --config configs/atlas_closed_loop_k4.yaml --out out/atlas64_k4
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
threads: 1
