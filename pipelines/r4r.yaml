# The R4R planner: the R2R planner fine-tuned on R4R with the nDTW teacher, which follows the reference path
# (R4R is scored on following it: CLS, nDTW). `stratxplore pipeline pipelines/r4r.yaml` after the default one.
version: 1
checkpoint: results/checkpoints/r4r.weights.pt
stages:
  - name: r4r
    train: configs/r4r.yaml
    init_weights: results/checkpoints/default.weights.pt
    set:
      rollout.teacher: ndtw
      train_episodes: 12800
      optim.epochs: 2
      validation.episodes: 300
  - name: switch
    study: calibrate
    planner: r4r
    options: {dataset: r4r, max_steps: 30, unseen_episodes: 1000}
    switch: {switch_candidates: unvisited}
publish: r4r
