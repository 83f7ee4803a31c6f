# Seconds per step: for tests and smoke runs.
model:
  hidden: 32
  heads: 2
  global_layers: 1
  local_layers: 1
  dropout: 0.0
  text: scratch
  text_dim: 32
  text_layers: 1
  feature_dim: 51
  freeze_text: false
embedding: glove
batch_size: 4
lr: 0.001
warmup_steps: 1
lr_schedule: constant
recipe: duet
epochs: 1
max_steps: 8
train_episodes: 16
val_episodes: 8
val_full_at_end: false
checkpoint_every: 2
log_every: 1
pretrain_steps: 20
