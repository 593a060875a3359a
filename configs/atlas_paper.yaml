# ATLAS at the paper's size (d = 512, 8 heads, 3 + 3 layers); all other settings default.
epochs: 40
batch_size: 32
lr: 3.0e-4
model:
  d_model: 512
