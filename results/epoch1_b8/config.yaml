model:
  hidden: 256
  heads: 4
  global_layers: 2
  local_layers: 1
  dropout: 0.1
  feature_dim: 385
  local_branch: panorama
  bev_cells: 441
  max_steps: 20
  text: minilm
  text_dim: 384
  text_layers: 6
  freeze_text: true
  vocab_size: 30522
  mrc_classes: 0
  og_dim: 0
embedding: minilm
batch_size: 8
lr: 0.0002
weight_decay: 0.01
warmup_steps: 200
epochs: 1
max_steps: 15
loss_lambda: 0.4
d_max: 3.0
teacher_prob:
- 1.0
- 0.5
seed: 0
train_split: train
train_episodes: null
val_splits:
- val_seen
- val_unseen
val_episodes: null
checkpoint_every: 200
log_every: 20
bf16: false
pretrain_tasks:
  mlm: 1.0
  sap: 1.0
  mrc: 1.0
  dp: 1.0
pretrain_steps: 2000
