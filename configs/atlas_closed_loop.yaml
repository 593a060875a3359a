# The ablation's d = 64 ATLAS with every modality (H + P + C + G) as one training, for closed-loop
# use (xrdt bench / xrdt calibrate --predictors atlas --atlas-run RUN):
#   xrdt synth --hours 3 --seed 1000 --out out/sessions
#   xrdt train --data out/sessions --config configs/atlas_closed_loop.yaml --out out/atlas64
#   xrdt calibrate --predictors kf --predictors kf-own --predictors atlas --atlas-run out/atlas64
# Measured (Intel Xeon, one thread): 12 epochs in 32 min (best epoch 11), test ADE / FDE
# 0.092 / 0.172 m. One thread leaves the second core of a 2-core machine to other work: with two
# threads and another job on the CPU an epoch took 34 min instead of 2.3.
epochs: 12
patience: 4
batch_size: 64
lr: 1.0e-3
stride: 5           # training windows every 0.5 s
eval_stride: 10
decoder_inputs: free
model:
  d_model: 64
  heads: 8
  encoder_layers: 3
  decoder_layers: 3
  residual_output: position
threads: 1
