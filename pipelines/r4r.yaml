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
  - name: calibrate
    description: the paper's switch, its threshold chosen on R4R's held-out sample (kept if the learned one loses)
    study: calibrate
    planner: r4r
    options: {dataset: r4r, max_steps: 30, unseen_episodes: 1000, spl_tolerance: 1}  # as the switch's
    switch: {switch_candidates: unvisited}
  - name: switch
    description: the learned switch, fit on forks of R4R train episodes (a quarter of R2R's sample, R4R's being
      three times as long), chosen on R4R's held-out sample
    study: switch
    planner: r4r
    options: {dataset: r4r, max_steps: 30, train_episodes: 1000, kinds: [linear]}
publish: r4r
