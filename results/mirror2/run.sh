#!/usr/bin/env bash
# A second epoch of the mirror augmentation (stage 7's recipe: DUET's two rollouts, one epoch of R2R train at
# batch 64, lr 1e-4 with a 25-update warm-up and cosine decay, half the episodes reflected left to right), from the
# committed checkpoint (stage 7's planner, stage 8's head), with seed 1 so that the episodes come in another order
# and another half of them is reflected. Judged as mirror.sh's runs: `study planner --max-steps 1`
# (results/first_step_runs.sh), SR / SPL on the fixed 300-episode subsets validated after the epoch, and the neural
# agent's SR / SPL on the whole splits (`compare`).
# usage: bash results/mirror2.sh [RUNS_DIR]   (writes results/mirror2.{md,json}; 64 min on 2 AVX2 cores)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
runs=${1:-runs/mirror2}
first_step_run "$runs" mirror2 configs/default.yaml recipe=duet epochs=1 lr=0.0001 warmup_steps=25 \
  val_episodes=300 val_full_at_end=false model.text_adapter_layers=1 mirror_prob=0.5 seed=1
first_step_run "$runs" committed
whole_splits "$runs" mirror2 committed
python "$(dirname "$0")/first_step_table.py" "$runs" results/mirror2 "seed:seed,mirror_prob:mirrored share" \
  committed mirror2
