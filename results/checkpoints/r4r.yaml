model:
  hidden: 256
  heads: 4
  global_layers: 2
  local_layers: 1
  dropout: 0.1
  feature_dropout: 0.0
  feature_dim: 385
  local_branch: panorama
  bev_cells: 441
  step_embeddings: 20
  text: minilm
  text_dim: 384
  text_layers: 6
  freeze_text: true
  text_adapter_layers: 1
  vocab_size: 30522
  mrc_classes: 0
  og_dim: 0
  geometry: true
  confidence_input: local+global
  revisit: true
embedding: minilm
features: null
view_objects: annotated
dataset: r4r
train_split: train
train_episodes: 3200
seed: 0
optim:
  batch_size: 32
  lr: 0.0001
  weight_decay: 0.01
  warmup_steps: 20
  lr_schedule: cosine
  lr_min: 0.05
  epochs: 6
  trainable: all
rollout:
  recipe: duet
  max_steps: 30
  sample_weight: 1.0
  teacher: shortest
loss:
  action_weight: 0.4
  d_max: 3.0
  first_step_weight: 1.0
  branch_weight: 0.0
  confidence_target: progress
  deviation_labels: paper
augment:
  mirror_prob: 0.0
  first_view_dropout: 0.0
  paths: null
validation:
  splits:
  - heldout
  - val_seen
  - val_unseen
  episodes: 200
  full_at_end: false
  select_on: null
runtime:
  batched_forward: true
  forward_buckets: 4
  threads: null
  text_cache: true
  bf16: null
  teacher_cache_mb: 4096
  device: cpu
  checkpoint_every: 25
  log_every: 10
pretrain:
  tasks:
    mlm: 1.0
    sap: 1.0
    mrc: 1.0
    dp: 1.0
  steps: 1000
