# The default: sized for CPU training on 2 cores (one IL epoch over R2R train in about 15 minutes).
model:
  hidden: 256
  heads: 4
  global_layers: 2
  local_layers: 1
  dropout: 0.1
  feature_dim: 385
  local_branch: panorama
  max_steps: 20
  text: minilm
  freeze_text: true
embedding: minilm
batch_size: 8
lr: 0.0002
warmup_steps: 200
epochs: 3
max_steps: 15
loss_lambda: 0.4
d_max: 3.0
teacher_prob: [1.0, 0.5]
seed: 0
checkpoint_every: 200
log_every: 20
pretrain_steps: 2000
