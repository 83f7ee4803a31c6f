#!/usr/bin/env bash
# The objects in sight (`view_objects=sighted`, features/sightlines.py: the view features hold, besides the objects
# listed at a viewpoint, those listed at viewpoints in sight of it within 8 m) against mirror2.sh's run at one
# budget: the same recipe from the committed checkpoint (DUET's two rollouts, one epoch of R2R train at batch 64,
# lr 1e-4 with a 25-update warm-up and cosine decay, half the episodes reflected, seed 1), only the views differ.
# Judged as mirror.sh's runs: `study planner --max-steps 1` (results/first_step_runs.sh), SR / SPL on the fixed
# 300-episode subsets validated after the epoch, and the neural agent's SR / SPL on the whole splits (`compare`).
# usage: bash results/sighted.sh [RUNS_DIR]   (writes results/sighted.{md,json}; 53 min for the sighted fine-tune
# and its studies on 2 AVX2 cores, as long again for mirror2's, which is reused when RUNS_DIR holds it)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
runs=${1:-runs/mirror2}
recipe=(recipe=duet epochs=1 lr=0.0001 warmup_steps=25 val_episodes=300 val_full_at_end=false
        model.text_adapter_layers=1 mirror_prob=0.5 seed=1)
first_step_run "$runs" mirror2 configs/default.yaml "${recipe[@]}"
first_step_run "$runs" sighted configs/default.yaml "${recipe[@]}" view_objects=sighted
first_step_run "$runs" committed
whole_splits "$runs" mirror2 sighted committed
python "$(dirname "$0")/first_step_table.py" "$runs" results/sighted "view_objects:view objects" \
  committed mirror2 sighted
