#!/usr/bin/env bash
# A third epoch on the sighted views: sighted.sh's recipe once more, from sighted2.sh's run (RUNS_DIR/sighted2),
# with seed 3 so that the episodes come in another order and another half of them is reflected. It asks whether the
# climb of val_seen from one epoch to two (39.28 to 42.02 SR) goes on past the committed planner. Judged as
# sighted.sh's runs.
# usage: bash results/sighted3.sh [RUNS_DIR]   (writes results/sighted3.{md,json}; needs sighted2.sh's runs in
# RUNS_DIR; 52 min on 2 AVX2 cores)
set -euo pipefail
runs=${1:-runs/mirror2}
FIRST_STEP_BASE=$runs/sighted2/best.weights.pt  # not exported: the init of the run below, not the table's base
source "$(dirname "$0")/first_step_runs.sh"
first_step_run "$runs" sighted3 configs/default.yaml recipe=duet epochs=1 lr=0.0001 warmup_steps=25 \
  val_episodes=300 val_full_at_end=false model.text_adapter_layers=1 mirror_prob=0.5 seed=3 view_objects=sighted
whole_splits "$runs" sighted3
python "$(dirname "$0")/first_step_table.py" "$runs" results/sighted3 "view_objects:view objects,seed:seed" \
  committed mirror2 sighted sighted2 sighted3
