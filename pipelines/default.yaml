# The committed R2R planner, rebuilt in one go: `stratxplore pipeline pipelines/default.yaml`.
# Trained on R2R train less the held-out houses; every epoch and setting is chosen on the held-out split
# (data/heldout.py). Each stage writes runs/pipeline/default/<stage>/; a rerun continues where it stopped, and writes
# the tables of results/default_* again.
version: 1
checkpoint: results/checkpoints/default.weights.pt
table: results/default_stages  # the training stages at their kept epochs
stages:
  - name: imitation
    description: teacher-forced imitation from scratch, with the trainable layer over the instruction's tokens
    train: configs/default.yaml
    set:
      model.text_adapter_layers: 1
  - name: duet
    description: DUET's recipe (a teacher-forced and a sampled rollout per batch)
    train: configs/default.yaml
    init: imitation
    set:
      model.text_adapter_layers: 1
      rollout.recipe: duet
      optim.epochs: 5
      optim.lr: 0.0002
      optim.warmup_steps: 100
  - name: mirror
    description: one epoch with half the episodes reflected left to right
    train: configs/default.yaml
    init: duet
    set:
      model.text_adapter_layers: 1
      rollout.recipe: duet
      optim.epochs: 1
      optim.lr: 0.0001
      optim.warmup_steps: 25
      augment.mirror_prob: 0.5
  - name: head
    description: the recovery-confidence head alone on the frozen planner, on its own (greedy and sampled) states
    train: configs/default.yaml
    init: mirror
    set:
      model.text_adapter_layers: 1
      optim.batch_size: 32
      optim.trainable: confidence
      optim.epochs: 1
      optim.lr: 0.001
      optim.warmup_steps: 10
      loss.confidence_target: remaining
      rollout.recipe: on_policy
      validation.splits: [heldout]
      validation.episodes: 100
      validation.full_at_end: false
  - name: prior
    description: the opening prior's BETA, by first-step accuracy on the held-out split
    study: prior
    planner: head
    table: results/default_prior
  - name: calibrate
    description: the paper's switch, its threshold and stop rule chosen on the held-out split (kept if the learned loses)
    study: calibrate
    planner: head
    table: results/default_calibration
    switch: {switch_candidates: unvisited}
    # spl_tolerance as the learned switch's: the two are compared on one rule; stop_thresholds: where the switch
    # fires and the planner's stop probability is at least P, stop (not the paper's; half its misses stop short).
    # The grid is finest where the held-out optimum lies; above 0.5 every switch loses SR to the planner alone.
    options: {spl_tolerance: 1, thresholds: [0.0, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5],
              stop_thresholds: [0.01, 0.02, 0.05, 0.1]}
  - name: switch
    description: the learned recovery switch, fit on forks of train episodes, chosen on the held-out split
    study: switch
    planner: head
    table: results/default_switch
    # where to explore learned from forks to the best 3; the stop rule crossed as in the calibrate stage
    options: {kinds: [linear], frontier_ranks: 3, stop_thresholds: [0.01, 0.02, 0.05, 0.1]}
  - name: relocation
    description: what stratxplore does once kidnapped (how far it walks back, and where), on held-out kidnaps
    study: relocation
    planner: head
    table: results/default_relocation
publish: head
