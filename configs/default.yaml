# The default: sized for CPU training on 2 cores. Teacher-forced imitation learning, batch 32, the steps of each
# rollout through the planner as one batch, a cosine learning-rate decay over 4 epochs (about 15 minutes an epoch here);
# a fixed 300-episode subset of each validation split after every epoch, the whole splits after the last.
# DUET's two-rollout recipe is `--set recipe=duet` (2.7x the time at an equal budget: results/ablation.md).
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
batch_size: 32
lr: 0.0003
warmup_steps: 200
lr_schedule: cosine
epochs: 4
max_steps: 15
loss_lambda: 0.4
d_max: 3.0
recipe: teacher_forced
val_episodes: 300

seed: 0
checkpoint_every: 100
log_every: 20
pretrain_steps: 2000
