# The options of issue 45 that change the planner from the start, each trained from scratch at the default's recipe
# (four teacher-forced epochs, then two of DUET's), compared on the held-out split: a larger hidden size, and the
# paper's pre-training (MLM, SAP, MRC, DP on train's expert paths) before it. The table gives each run's minutes:
# the pre-trained run spends its pre-training on top of the same imitation budget. The base's teacher-forced epochs
# are the default pipeline's `imitation` stage (the same config), so run this after that stage.
version: 1
table: results/choices_scratch
stages:
  - name: base
    train: configs/default.yaml
    init_weights: runs/pipeline/default/imitation/best.weights.pt
    set:
      model.text_adapter_layers: 1
      rollout.recipe: duet
      optim.epochs: 2
      optim.lr: 0.0002
      optim.warmup_steps: 100
  - name: hidden384_tf
    train: configs/default.yaml
    set:
      model.text_adapter_layers: 1
      model.hidden: 384
      model.heads: 6
  - name: hidden384
    train: configs/default.yaml
    init: hidden384_tf
    set:
      model.text_adapter_layers: 1
      model.hidden: 384
      model.heads: 6
      rollout.recipe: duet
      optim.epochs: 2
      optim.lr: 0.0002
      optim.warmup_steps: 100
  - name: pretraining
    train: configs/default.yaml
    pretrain: true
    set:
      model.text_adapter_layers: 1
      model.mrc_classes: 1091
      pretrain.steps: 6000
      optim.lr: 0.0002
  - name: pretrained_tf
    train: configs/default.yaml
    init: pretraining
    set:
      model.text_adapter_layers: 1
      model.mrc_classes: 1091
  - name: pretrained
    train: configs/default.yaml
    init: pretrained_tf
    set:
      model.text_adapter_layers: 1
      model.mrc_classes: 1091
      rollout.recipe: duet
      optim.epochs: 2
      optim.lr: 0.0002
      optim.warmup_steps: 100
