# Fine-tuning the R2R planner on R4R (generated from R2R train: 233,532 instructions), sized for 2 CPU cores:
# DUET's two-rollout recipe on 3,200 episodes per epoch (each epoch a different draw of the shuffled split), twice;
# up to 30 actions (R4R paths have 11 moves on average, R2R's 5); validated on fixed 200-episode subsets only (R4R
# val_unseen has 45,234 episodes: `stratxplore study r4r` scores a larger fixed sample).
# The committed R4R checkpoint is this config's fine-tune of the committed R2R planner with the shortest-route
# teacher for 6 epochs (600 batches), built by `stratxplore pipeline pipelines/r4r.yaml` (R2R weights without the
# text layer need --set model.text_adapter_layers=0).
model:
  hidden: 256
  heads: 4
  global_layers: 2
  local_layers: 1
  dropout: 0.1
  feature_dim: 385
  local_branch: panorama
  step_embeddings: 20
  text: minilm
  freeze_text: true
  text_adapter_layers: 1
embedding: minilm
dataset: r4r
train_episodes: 3200
seed: 0
optim:
  batch_size: 32
  lr: 0.0001
  warmup_steps: 20
  lr_schedule: cosine
  epochs: 2
rollout:
  max_steps: 30
  recipe: duet
loss:
  action_weight: 0.4
  d_max: 3.0
validation:
  episodes: 200
  full_at_end: false
runtime:
  checkpoint_every: 25
  log_every: 10
