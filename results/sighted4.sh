#!/usr/bin/env bash
# A fourth epoch on the sighted views: sighted.sh's recipe once more, from sighted3.sh's run (RUNS_DIR/sighted3),
# with seed 4 so that the episodes come in another order and another half of them is reflected. val_seen climbed
# 39.28, 42.02, 42.61 SR over three epochs; it asks whether a fourth passes the committed planner's 43.78. Judged
# as sighted.sh's runs.
# usage: bash results/sighted4.sh [RUNS_DIR]   (writes results/sighted4.{md,json}; needs sighted3.sh's runs in
# RUNS_DIR; 55 min on 2 AVX2 cores)
set -euo pipefail
runs=${1:-runs/mirror2}
FIRST_STEP_BASE=$runs/sighted3/best.weights.pt  # not exported: the init of the run below, not the table's base
source "$(dirname "$0")/first_step_runs.sh"
first_step_run "$runs" sighted4 configs/default.yaml recipe=duet epochs=1 lr=0.0001 warmup_steps=25 \
  val_episodes=300 val_full_at_end=false model.text_adapter_layers=1 mirror_prob=0.5 seed=4 view_objects=sighted
whole_splits "$runs" sighted4
python "$(dirname "$0")/first_step_table.py" "$runs" results/sighted4 "view_objects:view objects,seed:seed" \
  committed mirror2 sighted sighted2 sighted3 sighted4
