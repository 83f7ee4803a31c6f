# The default: sized for CPU training on 2 cores: one teacher-forced IL epoch over R2R train in about 16 minutes.
# With epochs > 1 the teacher-forcing probability falls linearly to teacher_prob[1]; measured here, a second epoch at
# 0.5 took 27.5 minutes (sampled rollouts run longer) and lowered val_unseen SR from 21.6 to 16.5 (results/README.md).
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
epochs: 1
max_steps: 15
loss_lambda: 0.4
d_max: 3.0
teacher_prob: [1.0, 0.5]
seed: 0
checkpoint_every: 200
log_every: 20
pretrain_steps: 2000
