# The ablation's training settings (xrdt ablation --config configs/atlas_ablation.yaml).
# d is set on the command line (--d-model, default 64): d = 512 for five configurations does not
# fit the 90-minute CPU budget; see README "ATLAS".
epochs: 20
patience: 5
batch_size: 64
lr: 5.0e-4
stride: 5           # training windows every 0.5 s
eval_stride: 10
decoder_inputs: teacher
model:
  heads: 8
  encoder_layers: 3
  decoder_layers: 3
