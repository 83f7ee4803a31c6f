# The R4R planner: the R2R planner fine-tuned on R4R. R4R paths are not shortest paths and R4R is scored on following
# them (CLS, nDTW), so both teachers are trained at the same budget (configs/r4r.yaml: 3,200 episodes an epoch,
# twice) and compared on the held-out split's R4R paths by SR + SPL (table: results/r4r_teacher). The shortest-route
# teacher won there (the nDTW one follows the paths better and succeeds less), and the same teacher trained three
# times as long won again and is published.
# `stratxplore pipeline pipelines/r4r.yaml` after the default one.
version: 1
checkpoint: results/checkpoints/r4r.weights.pt
stages:
  - name: shortest
    description: the teacher that sends the agent to the goal by the shortest route
    train: configs/r4r.yaml
    init_weights: results/checkpoints/default.weights.pt
    set:
      rollout.teacher: shortest
  - name: ndtw
    description: the nDTW teacher, which follows the reference path
    train: configs/r4r.yaml
    init_weights: results/checkpoints/default.weights.pt
    set:
      rollout.teacher: ndtw
  - name: shortest_long
    description: the teacher that won at that budget, three times as long (6 epochs, 600 batches)
    train: configs/r4r.yaml
    init_weights: results/checkpoints/default.weights.pt
    set:
      rollout.teacher: shortest
      optim.epochs: 6
  - name: calibrate
    description: the paper's switch, its threshold and stop rule chosen on R4R's held-out sample (kept if the learned one loses)
    study: calibrate
    planner: shortest_long
    # spl_tolerance as the switch's; the stop rule as on R2R (a quarter of R4R's misses pass the goal). Above 0.2
    # every threshold lost 4 SR or more to the planner alone with the rule off.
    options: {dataset: r4r, max_steps: 30, unseen_episodes: 1000, spl_tolerance: 1, thresholds: [0.0, 0.1, 0.2],
              stop_thresholds: [0.02, 0.05, 0.1]}
    switch: {switch_candidates: unvisited}
    table: results/r4r_calibration
  - name: switch
    description: the learned switch, fit on forks of R4R train episodes (a quarter of R2R's sample, R4R's being
      three times as long), chosen on R4R's held-out sample
    study: switch
    planner: shortest_long
    # the stop rule crossed as in the calibrate stage; one exploration an episode (the forks explore once); gain
    # thresholds where it fires in 3% to 52% of episodes (at 0 it fired in 76% and lost 1.5 SPL, at 0.15 in 0.6%)
    options: {dataset: r4r, max_steps: 30, train_episodes: 1000, kinds: [linear], caps: [1],
              thresholds: [0.03, 0.06, 0.09, 0.12], stop_thresholds: [0.02, 0.05, 0.1]}
    table: results/r4r_switch
  - name: detector
    description: the progress detector (the chance of being lost, fit on the planner's own rollouts of R4R train
      episodes) as the switch, in use where it beats the switch the stages before chose on R4R's held-out sample
    study: detector
    planner: shortest_long
    # after the switch stage, which it is judged against: it reads the switch in use that stage saved; a detector
    # that fires when lost may be lost again after exploring, so a second exploration is tried
    options: {dataset: r4r, caps: [1, 2]}
    table: results/r4r_progress_detector
table: results/r4r_teacher
publish: shortest_long
