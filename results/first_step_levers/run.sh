#!/usr/bin/env bash
# Two more levers for the first decision, where the planner is least accurate and the gap between seen and unseen
# houses is widest (0.64 against 0.56), each in a fine-tune of the committed planner at one budget (DUET's recipe,
# two epochs of R2R train, lr 7e-5 with a 50-update warm-up and cosine decay) against the same fine-tune without it:
# - environmental dropout (EnvDrop, `model.feature_dropout`): one mask over the feature channels per decision,
#   shared by its views and nodes, so that the training houses' objects read as an unseen house's might;
# - a trainable layer over the instruction's tokens (`model.text_adapter_layers`), on top of the frozen MiniLM,
#   which the planner otherwise only cross-attends to (it starts as the identity).
# Each judged by `study planner --max-steps 1` (results/first_step_runs.sh), by SR / SPL on the fixed 300-episode
# subsets validated after the last epoch, and by the neural agent's SR / SPL on the whole splits (`compare`). The
# run without either is results/local_depth.sh's one-layer run: copy runs/local_depth/local1 to RUNS_DIR/none to
# skip training it again.
# usage: bash results/first_step_levers.sh [RUNS_DIR]   (writes results/first_step_levers.{md,json}; about 2 h)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
runs=${1:-runs/first_step_levers}
common=(batch_size=32 recipe=duet epochs=2 lr=0.00007 warmup_steps=50 val_episodes=300 val_full_at_end=false)
first_step_run "$runs" committed
first_step_run "$runs" none configs/default.yaml "${common[@]}"
first_step_run "$runs" envdrop0.3 configs/default.yaml "${common[@]}" model.feature_dropout=0.3
first_step_run "$runs" text_adapter1 configs/default.yaml "${common[@]}" model.text_adapter_layers=1
names="committed none envdrop0.3 text_adapter1"
# shellcheck disable=SC2086
whole_splits "$runs" $names
python "$(dirname "$0")/first_step_table.py" "$runs" results/first_step_levers \
  "feature_dropout:feature dropout,text_adapter_layers:text adapter layers" $names
