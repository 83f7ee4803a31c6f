#!/usr/bin/env bash
# Each branch supervised on its own (`branch_weight`, train/imitation.py ActionLoss): at the first decision the
# fused scores are right in 0.585 of val_unseen's first steps, the global branch alone in 0.50 and the local branch
# (the one that reads the exact candidate angles) in 0.46, 0.34 where the instruction opens "turn around"
# (`study planner`, results/studies/planner_val_unseen.md). With branch_weight w the loss adds w times each
# branch's own CE (the global over the map's nodes, the local over stop and the candidates), so each must ground
# the instruction's directions itself. A fine-tune of the committed planner at stage 7's recipe (DUET's two
# rollouts, one epoch at batch 64, lr 1e-4, half the episodes reflected, seed 1): mirror2.sh's run with w = 0.5.
# The same fine-tune with w = 0 is mirror2.sh's row (trained in float32 on 2 AVX2 cores); CONTROL=1 trains it
# again here too, on this machine. Judged as mirror.sh's runs (results/first_step_runs.sh) and by the neural agent
# on the whole splits.
# usage: [CONTROL=1] bash results/branch_loss.sh [RUNS_DIR]   (writes results/branch_loss.{md,json}; 42 min of
# training per run on 2 cores with bfloat16, then 16 min of studies for the committed row and one run)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
option_vs_control "${1:-runs/branch_loss}" results/branch_loss branch_weight "branch weight" branch0.5 0.5
