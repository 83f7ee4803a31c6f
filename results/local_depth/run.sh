#!/usr/bin/env bash
# Is the local branch (one layer) too shallow to bind the instruction's directions to the candidates at the first
# decision, where the planner is least accurate? Two fine-tunes of the committed planner at one budget (DUET's
# recipe, two epochs of R2R train, lr 7e-5 with a 50-update warm-up and cosine decay), differing only in its depth:
# one layer as committed, or two (the second grown near the identity: `load_matching_weights`). Each judged by
# `study planner --max-steps 1` (results/first_step_runs.sh) and by SR / SPL on the fixed 300-episode subsets
# validated after the last epoch. The committed checkpoint is the first row.
# usage: bash results/local_depth.sh [RUNS_DIR]   (writes results/local_depth.{md,json}; about 2 h)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
runs=${1:-runs/local_depth}
common=(batch_size=32 recipe=duet epochs=2 lr=0.00007 warmup_steps=50 val_episodes=300 val_full_at_end=false)
names="committed local1 local2"
first_step_run "$runs" committed
first_step_run "$runs" local1 configs/default.yaml "${common[@]}" model.local_layers=1
first_step_run "$runs" local2 configs/default.yaml "${common[@]}" model.local_layers=2
python "$(dirname "$0")/first_step_table.py" "$runs" results/local_depth "local_layers:local layers" $names
