#!/usr/bin/env bash
# Epoch N (2 and up) on the sighted views: sighted.sh's recipe once more, from epoch N-1's run (RUNS_DIR/sighted for
# N = 2, else RUNS_DIR/sighted<N-1>), with seed N so that the episodes come in another order and another half of them
# is reflected. Each epoch asks whether val_seen goes on climbing past the committed planner; judged as sighted.sh's
# runs. The table lists every epoch up to N.
# usage: bash results/sighted_epoch.sh N [RUNS_DIR]   (writes results/sighted<N>.{md,json}; needs epochs 1 to N-1 in
# RUNS_DIR; 44 to 55 min on 2 AVX2 cores)
set -euo pipefail
n=${1:?usage: bash results/sighted_epoch.sh N [RUNS_DIR]   (N >= 2)}
runs=${2:-runs/mirror2}
[ "$n" -ge 2 ] || { echo "sighted_epoch.sh: N must be 2 or more (epoch 1 is results/sighted.sh), got $n" >&2; exit 2; }
epoch_run() { if [ "$1" -eq 1 ]; then echo sighted; else echo "sighted$1"; fi; }
FIRST_STEP_BASE=$runs/$(epoch_run $((n - 1)))/best.weights.pt  # not exported: the init of the run below, not the table's base
source "$(dirname "$0")/first_step_runs.sh"
name=$(epoch_run "$n")
first_step_run "$runs" "$name" configs/default.yaml recipe=duet epochs=1 lr=0.0001 warmup_steps=25 \
  val_episodes=300 val_full_at_end=false model.text_adapter_layers=1 mirror_prob=0.5 seed="$n" view_objects=sighted
whole_splits "$runs" "$name"
rows=(committed mirror2)
for ((i = 1; i <= n; i++)); do rows+=("$(epoch_run "$i")"); done
python "$(dirname "$0")/first_step_table.py" "$runs" "results/$name" "view_objects:view objects,seed:seed" "${rows[@]}"
