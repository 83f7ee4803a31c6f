#!/usr/bin/env bash
# A second epoch on the sighted views: sighted.sh's recipe once more, from its run (RUNS_DIR/sighted), with seed 2
# so that the episodes come in another order and another half of them is reflected. It asks whether the val_seen
# loss of sighted.sh's one epoch is the planner still refitting to the new views. Judged as sighted.sh's runs.
# usage: bash results/sighted2.sh [RUNS_DIR]   (writes results/sighted2.{md,json}; needs sighted.sh's runs in
# RUNS_DIR; 44 min on 2 AVX2 cores)
set -euo pipefail
runs=${1:-runs/mirror2}
FIRST_STEP_BASE=$runs/sighted/best.weights.pt  # not exported: the init of the run below, not the table's base
source "$(dirname "$0")/first_step_runs.sh"
first_step_run "$runs" sighted2 configs/default.yaml recipe=duet epochs=1 lr=0.0001 warmup_steps=25 \
  val_episodes=300 val_full_at_end=false model.text_adapter_layers=1 mirror_prob=0.5 seed=2 view_objects=sighted
whole_splits "$runs" sighted2
python "$(dirname "$0")/first_step_table.py" "$runs" results/sighted2 "view_objects:view objects,seed:seed" \
  committed mirror2 sighted sighted2
