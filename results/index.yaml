# Every study in results/, one folder each: what it is, whether its table is the current figure, and the command
# that reproduces it. `python tools/results_index.py` writes results/INDEX.md from this file (a test checks it).
# status: current (the figures the README and the committed checkpoint stand on), superseded (a later run replaced
# it; kept for the comparison), not adopted (an option measured and left off).
# command: a stratxplore command of this version; script: a script that ran at tag lab-scripts-2026-12-23 (its
# command line is that version's; `git checkout lab-scripts-2026-12-23` and run it from there).
# A superseded or not-adopted entry's command ran on the checkpoint of its day (INDEX.md says where the one before
# the pipeline's is).
default_stages: {title: "The committed planner's training stages, each at its epoch chosen on heldout", status: current,
                 command: "stratxplore pipeline pipelines/default.yaml",
                 note: "the pipeline writes it each time it runs; rebuilding every stage took 4.9 hours, 3.4 of them training, before the calibrate stage's grid grew to 40 switches (22 min alone)"}
default_prior: {title: "The committed planner's opening prior, chosen on heldout", status: current,
                command: "stratxplore pipeline pipelines/default.yaml", note: "its prior stage"}
default_calibration: {title: "The committed planner's paper switch, its threshold and stop rule chosen on heldout", status: current,
                      command: "stratxplore pipeline pipelines/default.yaml", note: "its calibrate stage"}
default_switch: {title: "The committed planner's learned switch against the paper's, on heldout; the detector",
                 status: current, command: "stratxplore pipeline pipelines/default.yaml",
                 note: "its switch stage; it ran before the calibrate and switch stages crossed their grids with the stop rule, so it compares the learned switch without the rule with c_thresh 0.1 alone (46.40 / 37.09 on heldout); the switch saved now scores 47.88 / 36.41 there, and the learned one (46.26 / 37.01) loses to both"}
default_relocation: {title: "What the committed planner's stratxplore does once kidnapped, chosen on heldout kidnaps",
                     status: current, command: "stratxplore pipeline pipelines/default.yaml",
                     note: "its relocation stage"}
ablations_default: {title: "Bounds of recovery on the committed planner, both whole val splits (switch and frontier)",
                    status: current,
                    command: "stratxplore study ablations --checkpoint results/checkpoints/default.weights.pt --wrapped neural --groups switch choice --out results/ablations_default"}
r2r: {title: "R2R, every agent on both val splits (Table I)", status: current,
      command: "stratxplore study r2r --checkpoint results/checkpoints/default.weights.pt"}
r4r: {title: "R4R, every agent on 1,000-episode samples of both val splits (Table II)", status: current,
      command: "stratxplore study r4r --checkpoint results/checkpoints/r4r.weights.pt"}
r4r_teacher: {title: "The R4R planner's teacher, shortest route or nDTW, at an equal budget, then its budget, chosen on heldout",
              status: current, command: "stratxplore pipeline pipelines/r4r.yaml",
              note: "its training stages; README.md has the 1,000-episode comparison and its commands"}
r4r_calibration: {title: "The R4R planner's paper switch, its threshold chosen on R4R heldout", status: current,
                  command: "stratxplore pipeline pipelines/r4r.yaml", note: "its calibrate stage"}
r4r_switch: {title: "The R4R planner's learned switch against the paper's, on R4R heldout; the detector",
             status: current, command: "stratxplore pipeline pipelines/r4r.yaml", note: "its switch stage; the progress detector (r4r_progress_detector) beat it and replaced it in use"}
kidnap: {title: "Kidnapping: Visited, Guiding, 3-hop, Close (Table III)", status: current,
         command: "stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt --split val_unseen --seeds 0 1 2"}
progress_detector: {title: "A progress detector (the chance of being lost) fit on the planner's train rollouts, as a detector and as the switch; chosen on heldout",
                    status: not adopted,
                    command: "stratxplore study detector --checkpoint results/checkpoints/default.weights.pt",
                    note: "19 min; its best switch (46.75 / 37.29 on heldout) loses to the paper's switch in use (47.88 / 36.41), so nothing is saved"}
r4r_progress_detector: {title: "The progress detector on the R4R planner, as a detector and as the switch; chosen on R4R heldout's fixed 1,000 episodes",
                        status: current,
                        command: "stratxplore study detector --dataset r4r --checkpoint results/checkpoints/r4r.weights.pt --caps 1 2 --out results/r4r_progress_detector",
                        note: "39 min; the detector stage of pipelines/r4r.yaml runs the same; its switch (above 0.7, at most 1 exploration) beats the learned switch before on heldout (27.20 / 10.76 against 26.40 / 9.90), is saved beside the checkpoint as the switch in use, and scores 25.80 on val_unseen against the planner's 24.10"}
r4r_progress_detector_stop: {title: "The R4R switch in use (the progress detector) with the stop rule, on R4R heldout's fixed 1,000 episodes",
                             status: not adopted,
                             command: "stratxplore study detector --dataset r4r --checkpoint results/checkpoints/r4r.weights.pt --thresholds 0.7 --caps 1 --stop-thresholds 0.02 0.05 0.1 --out results/r4r_progress_detector_stop",
                             note: "30 min; the stop rule at 0.02, 0.05 and 0.1 gains SPL (up to 11.16 against 10.76) and loses 0.9 to 5.0 SR, so the rule stays off"}
learned_switch: {title: "The previous checkpoint's learned switch, chosen on val_seen, the detector",
                 status: superseded,
                 command: "stratxplore study switch --selection val_seen --checkpoint results/checkpoints/default.weights.pt",
                 note: "its forks were collected on train before train left out the held-out houses (412 of the 3,807 forked episodes are in them), so this version refuses that collection and a rerun fits a different switch on train less those houses; default_switch is its refit under the rule, on the pipeline's planner"}
stopping_r2r: {title: "Where the R2R planner stops, by reference length (val_unseen)", status: current,
               command: "stratxplore study stopping --checkpoint results/checkpoints/default.weights.pt --out results/stopping_r2r"}
stopping_r4r: {title: "Where the R4R planner stops, by reference length (1,000 val_unseen episodes)", status: current,
               command: "stratxplore study stopping --dataset r4r --checkpoint results/checkpoints/r4r.weights.pt --episodes 1000 --out results/stopping_r4r"}
default: {title: "The previous checkpoint, alone and wrapped, on both whole val splits (predictions and metrics)",
          status: superseded, script: evaluate_default.sh,
          note: "its README has the eight commands that trained it, on train with the held-out houses"}
planner_val_unseen: {title: "What the committed planner learned, on val_unseen", status: current,
                     command: "stratxplore study planner --checkpoint results/checkpoints/default.weights.pt --split val_unseen --out results/planner_val_unseen"}
planner_val_unseen_without_opening_prior: {title: "The same without the opening prior", status: current,
                                           command: "stratxplore study planner --checkpoint results/checkpoints/default.weights.pt --split val_unseen --planner opening_prior=0 --out results/planner_val_unseen_without_opening_prior"}
confidence_val_seen: {title: "The recovery confidence as a detector, val_seen", status: current,
                      command: "stratxplore study confidence --checkpoint results/checkpoints/default.weights.pt --split val_seen --out results/confidence_val_seen"}
confidence_val_unseen: {title: "The recovery confidence as a detector, val_unseen", status: current,
                        command: "stratxplore study confidence --checkpoint results/checkpoints/default.weights.pt --split val_unseen --out results/confidence_val_unseen"}
recovery_calibration_unvisited: {title: "The previous checkpoint's switch, chosen on val_seen (unvisited candidates)",
                                 status: superseded,
                                 command: "stratxplore study calibrate --selection val_seen --checkpoint results/checkpoints/default.weights.pt --switch switch_candidates=unvisited --no-save --out results/recovery_calibration_unvisited"}
recovery_calibration_r4r: {title: "The previous R4R planner's switch, chosen on R4R val_seen", status: superseded,
                           note: "on the R4R checkpoint of its day, `git show bd17ee7:results/checkpoints/r4r.weights.pt`; r4r_calibration is its rerun on the pipeline's R4R planner, chosen on heldout",
                           command: "stratxplore study calibrate --selection val_seen --dataset r4r --checkpoint results/checkpoints/r4r.weights.pt --switch switch_candidates=unvisited --max-steps 30 --unseen-episodes 1000 --no-save --out results/recovery_calibration_r4r"}
recovery_calibration_heuristic: {title: "The heuristic's switch on R2R (114 switches; HEURISTIC_SWITCH)", status: current,
                                 command: "stratxplore study calibrate --selection val_seen --out results/recovery_calibration_heuristic"}
recovery_calibration_heuristic_r4r: {title: "The heuristic's switch on R4R", status: current,
                                     command: "stratxplore study calibrate --selection val_seen --dataset r4r --unseen-episodes 1000 --out results/recovery_calibration_heuristic_r4r"}
recovery_study: {title: "Recovery around the heuristic, the paper's switch", status: current,
                 command: "stratxplore study recovery --paper-switch --out results/recovery_study"}
recovery_study_unvisited: {title: "Recovery around the heuristic, its chosen switch", status: current,
                           command: "stratxplore study recovery --out results/recovery_study_unvisited"}
recovery_study_released: {title: "Recovery around the heuristic, the released code's variant", status: current,
                          command: "stratxplore study recovery --paper-switch --released-variant --out results/recovery_study_released"}
opening_prior: {title: "The previous checkpoint's opening prior, chosen on val_seen", status: superseded,
                script: opening_prior.sh}
mirror: {title: "The mirror augmentation (stage 7 of the previous checkpoint)", status: superseded, script: mirror.sh}
confidence_head: {title: "The recovery-confidence head's target and rollouts (the previous checkpoint's stages 4, 6, 8)",
                  status: superseded,
                  script: confidence_head.sh}
first_step_levers: {title: "Feature dropout and the text adapter (the previous checkpoint's stage 5)", status: superseded,
                    script: first_step_levers.sh}
ablation: {title: "Planner ablations at an equal training budget", status: current, script: ablation.sh}
candidate_committed: {title: "The previous checkpoint measured as a candidate is", status: superseded, script: candidate.sh}
kidnap_relocated_sweep: {title: "The switch after a relocation, on val_seen Close kidnaps (chose the committed settings)",
                         status: superseded, script: kidnap_relocated_sweep.sh,
                         note: "run before Close excluded the agent's own node; the settings it chose are the committed ones"}
kidnap_return_sweep: {title: "Walking back after a relocation, on val_seen Close kidnaps (chose the committed steps)",
                      status: superseded, script: kidnap_return_sweep.sh,
                      note: "run before Close excluded the agent's own node; the settings it chose are the committed ones"}
kidnap_return_gate: {title: "Where to walk back, all four kidnaps on val_seen (chose the committed gate)",
                     status: superseded, script: kidnap_return_gate.sh,
                     note: "run before Close excluded the agent's own node; the settings it chose are the committed ones"}
kidnap_val_seen: {title: "Kidnapping on val_seen, before the opening prior and the relocation settings", status: superseded,
                  command: "stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt --split val_seen --seeds 0 1 2 --agents neural stratxplore --planner opening_prior=0 --switch relocated_threshold=none relocated_stop_threshold=none relocated_return_steps=0 --out results/kidnap_val_seen"}
kidnap_without_opening_prior: {title: "Kidnapping without the opening prior and the relocation settings", status: superseded,
                               command: "stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt --split val_unseen --seeds 0 1 2 --planner opening_prior=0 --switch relocated_threshold=none relocated_stop_threshold=none relocated_return_steps=0 --out results/kidnap_without_opening_prior"}
kidnap_without_relocated: {title: "Kidnapping before the relocation settings", status: superseded,
                           command: "stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt --split val_unseen --seeds 0 1 2 --switch relocated_threshold=none relocated_stop_threshold=none relocated_return_steps=0 --out results/kidnap_without_relocated"}
kidnap_without_return: {title: "Kidnapping before the walk back", status: superseded,
                        command: "stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt --split val_unseen --seeds 0 1 2 --switch relocated_threshold=0.5 relocated_stop_threshold=0.02 relocated_return_steps=0 --out results/kidnap_without_return"}
kidnap_stratxplore_alone: {title: "Kidnapping, stratxplore alone (timed)", status: superseded,
                           command: "stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt --split val_unseen --seeds 0 1 2 --agents stratxplore --planner opening_prior=0 --switch relocated_threshold=none relocated_stop_threshold=none relocated_return_steps=0 --out results/kidnap_stratxplore_alone"}
ablations: {title: "Bounds and ablations of recovery (the previous checkpoint)", status: superseded,
            command: "stratxplore study ablations --checkpoint runs/text_adapter_head/best.weights.pt --episodes 400 --out results/ablations",
            note: "run on stage 6's checkpoint (results/default/README.md says how to get it)"}
recovery_calibration: {title: "The switch over every candidate (stage 6's checkpoint)", status: superseded,
                       command: "stratxplore study calibrate --selection val_seen --checkpoint runs/text_adapter_head/best.weights.pt --switch switch_candidates=all --spl-tolerance none --no-save --out results/recovery_calibration"}
epoch1_b8: {title: "An earlier planner (one epoch at batch 8)", status: superseded, script: evaluate_default.sh}
epoch2_b8: {title: "An earlier planner (two epochs at batch 8)", status: superseded, script: evaluate_default.sh}
recovery_calibration_frontier_confidence: {title: "Frontier choice: the confidence's favourite", status: not adopted,
                                           command: "stratxplore study calibrate --selection val_seen --checkpoint runs/text_adapter_head/best.weights.pt --switch switch_candidates=unvisited frontier_choice=confidence --thresholds 0.1 0.2 0.3 0.4 0.5 --no-save --out results/recovery_calibration_frontier_confidence"}
recovery_calibration_frontier_planner: {title: "Frontier choice: the planner's own scores over its map", status: not adopted,
                                        command: "stratxplore study calibrate --selection val_seen --checkpoint runs/text_adapter_head/best.weights.pt --switch switch_candidates=unvisited frontier_choice=planner --first 1021 --no-save --out results/recovery_calibration_frontier_planner"}
recovery_calibration_frontier_learned: {title: "Frontier choice: a learned score", status: not adopted,
                                        command: "stratxplore study calibrate --selection val_seen --checkpoint runs/text_adapter_head/best.weights.pt --switch switch_candidates=unvisited frontier_choice=learned --thresholds 0.1 0.2 0.3 0.5 --first 1021 --out results/recovery_calibration_frontier_learned"}
recovery_calibration_stop: {title: "The switch that stops where the planner would", status: not adopted,
                            command: "stratxplore study calibrate --selection val_seen --checkpoint results/checkpoints/default.weights.pt --switch switch_candidates=unvisited stop_threshold=0.05 --planner opening_prior=0 --no-save --out results/recovery_calibration_stop"}
recovery_calibration_r4r_nearest: {title: "R4R: the nearest frontier instead of S", status: not adopted,
                                   command: "stratxplore study calibrate --selection val_seen --dataset r4r --checkpoint results/checkpoints/r4r.weights.pt --switch switch_candidates=unvisited frontier_choice=nearest --max-steps 30 --unseen-episodes 1000 --no-save --out results/recovery_calibration_r4r_nearest"}
recovery_calibration_r4r_remaining_head: {title: "R4R: a head retrained on the remaining-path target", status: not adopted,
                                          note: "needs the retrained head of results/r4r/README.md",
                                          command: "stratxplore study calibrate --selection val_seen --dataset r4r --checkpoint runs/r4r_remaining_head/best.weights.pt --switch switch_candidates=unvisited --max-steps 30 --unseen-episodes 1000 --no-save --out results/recovery_calibration_r4r_remaining_head"}
kidnap_close_sweep: {title: "The switch's threshold and frontier choice against Close kidnaps", status: not adopted,
                     script: kidnap_close_sweep.sh}
kidnap_stop_sweep: {title: "Stopping where the switch fires, against Close kidnaps", status: not adopted,
                    script: kidnap_stop_sweep.sh}
kidnap_stop_at_best: {title: "DUET's end at the step limit, against Close kidnaps", status: not adopted,
                      script: kidnap_stop_at_best.sh}
first_step: {title: "First-step weight and learning rate", status: not adopted, script: first_step.sh}
local_depth: {title: "A deeper local branch", status: not adopted, script: local_depth.sh}
branch_loss: {title: "Each branch supervised on its own", status: not adopted, script: branch_loss.sh}
first_view_dropout: {title: "First decisions without views", status: not adopted, script: first_view_dropout.sh}
text_adapter2: {title: "A second text layer", status: not adopted, script: text_adapter2.sh}
batch_size: {title: "Batch size", status: not adopted, script: batch_size.sh}
mirror2: {title: "A second mirror epoch", status: not adopted, script: mirror2.sh}
mirror_ensemble: {title: "The mirror ensemble at inference", status: not adopted, script: mirror_ensemble.sh}
soups: {title: "Weight averages of fine-tunes", status: not adopted, script: soups.sh}
pretraining: {title: "Pre-training (MLM, SAP, MRC, DP), 300 batches", status: not adopted, script: pretraining.sh}
pretraining_3000: {title: "Pre-training, 3,000 batches", status: not adopted, script: pretraining.sh,
                   note: "PRETRAINING_OUT=results/pretraining_3000 bash results/pretraining.sh runs/pretraining 3000"}
sighted: {title: "The objects in sight, one epoch", status: not adopted, script: sighted.sh,
          note: "chosen against on val_seen; the planner issue reconsiders it on a held-out split"}
sighted2: {title: "The objects in sight, epoch 2", status: not adopted, script: sighted_epoch.sh, note: "argument 2"}
sighted3: {title: "The objects in sight, epoch 3", status: not adopted, script: sighted_epoch.sh, note: "argument 3"}
sighted4: {title: "The objects in sight, epoch 4", status: not adopted, script: sighted_epoch.sh, note: "argument 4"}
sighted5: {title: "The objects in sight, epoch 5", status: not adopted, script: sighted_epoch.sh, note: "argument 5"}
