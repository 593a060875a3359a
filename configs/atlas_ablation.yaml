# The ablation's training settings (xrdt ablation --config configs/atlas_ablation.yaml).
# d is set on the command line (--d-model, default 64): d = 512 for five configurations does not
# fit the 90-minute CPU budget; see README "ATLAS".
epochs: 12
patience: 4
batch_size: 64
lr: 1.0e-3
stride: 5           # training windows every 0.5 s
eval_stride: 10
decoder_inputs: free
model:
  heads: 8
  encoder_layers: 3
  decoder_layers: 3
  residual_output: position
