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
train_episodes: 16
optim:
  batch_size: 4
  lr: 0.001
  warmup_steps: 1
  lr_schedule: constant
  epochs: 1
rollout:
  recipe: duet
  max_steps: 8
validation:
  episodes: 8
  full_at_end: false
runtime:
  checkpoint_every: 2
  log_every: 1
pretrain:
  steps: 20
