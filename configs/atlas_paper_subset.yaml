# The paper-size model (d = 512) on a subset, to show it trains and evaluates on this CPU
# (the five-configuration ablation uses a smaller d; see README "ATLAS").
epochs: 2
batch_size: 32
lr: 3.0e-4
stride: 10
max_train_windows: 1000
max_eval_windows: 300
decoder_inputs: free
model:
  d_model: 512
