# DUET's size (hidden 768, 4 global + 4 local layers, 12 heads, MiniLM fine-tuned) and recipe (a teacher-forced and
# a sampled rollout per batch): for GPUs.
model:
  hidden: 768
  heads: 12
  global_layers: 4
  local_layers: 4
  dropout: 0.1
  text: minilm
  freeze_text: false
embedding: minilm
optim:
  batch_size: 16
  lr: 0.00005
  warmup_steps: 1000
  epochs: 10
rollout:
  max_steps: 15
  recipe: duet
runtime:
  bf16: true
