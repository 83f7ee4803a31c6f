# The options of issue 45 that fine-tune the planner, each for one epoch of DUET's recipe from the default
# pipeline's `duet` stage (the same start and budget), compared on the held-out split:
# `stratxplore pipeline pipelines/choices.yaml` after `pipelines/default.yaml` has run its duet stage, and after
# `stratxplore data augment --paths 10000 --out runs/augment/speaker_free.json` for the augmentation's stage.
version: 1
table: results/choices_finetune
stages:
  - name: control
    description: one more epoch, nothing changed
    train: configs/default.yaml
    init_weights: runs/pipeline/default/duet/best.weights.pt
    set:
      model.text_adapter_layers: 1
      rollout.recipe: duet
      optim.epochs: 1
      optim.lr: 0.0001
      optim.warmup_steps: 25
  - name: mirror
    description: half the episodes reflected left to right
    train: configs/default.yaml
    init_weights: runs/pipeline/default/duet/best.weights.pt
    set:
      model.text_adapter_layers: 1
      rollout.recipe: duet
      optim.epochs: 1
      optim.lr: 0.0001
      optim.warmup_steps: 25
      augment.mirror_prob: 0.5
  - name: sighted
    description: the view features hold the objects in sight beyond the annotated ones
    train: configs/default.yaml
    init_weights: runs/pipeline/default/duet/best.weights.pt
    set:
      model.text_adapter_layers: 1
      rollout.recipe: duet
      optim.epochs: 1
      optim.lr: 0.0001
      optim.warmup_steps: 25
      view_objects: sighted
  - name: mirror_sighted
    description: both
    train: configs/default.yaml
    init_weights: runs/pipeline/default/duet/best.weights.pt
    set:
      model.text_adapter_layers: 1
      rollout.recipe: duet
      optim.epochs: 1
      optim.lr: 0.0001
      optim.warmup_steps: 25
      augment.mirror_prob: 0.5
      view_objects: sighted
  - name: speaker_free
    description: train's instructions and as many generated ones (the same 12,623 episodes an epoch)
    train: configs/default.yaml
    init_weights: runs/pipeline/default/duet/best.weights.pt
    set:
      model.text_adapter_layers: 1
      rollout.recipe: duet
      optim.epochs: 1
      optim.lr: 0.0001
      optim.warmup_steps: 25
      augment.paths: runs/augment/speaker_free.json
      train_episodes: 12623
