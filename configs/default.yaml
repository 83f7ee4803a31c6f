# The default: sized for CPU training on 2 cores. Teacher-forced imitation learning, batch 64, the steps of each
# rollout through the planner as one batch (in 4 groups of similar map size), the teacher-forced rows of each path
# kept for the run, bfloat16 products where the CPU has them (AMX, AVX512-BF16), a cosine learning-rate decay over
# 4 epochs; a fixed 300-episode subset of each validation split after every epoch, the whole splits after the last.
# DUET's two-rollout recipe is `--set rollout.recipe=duet`; pipelines/default.yaml builds the committed checkpoint.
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
embedding: minilm
seed: 0
optim:
  # Batch 64 with the learning rate scaled by sqrt(2) learned as well as batch 32 at 3e-4 in three epochs from
  # scratch (val_seen SR 26.84 against 25.07, val_unseen 25.33 against 25.59) in 0.81x the wall-clock.
  batch_size: 64
  lr: 0.00042
  warmup_steps: 100
  lr_schedule: cosine
  epochs: 4
rollout:
  recipe: teacher_forced
  max_steps: 15
loss:
  action_weight: 0.4
  d_max: 3.0
validation:
  episodes: 300
runtime:
  checkpoint_every: 100
  log_every: 20
pretrain:
  steps: 2000
