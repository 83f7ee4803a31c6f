#!/usr/bin/env bash
# The mirror augmentation (`mirror_prob`, train/mirror.py: an episode's teacher-forced rows seen reflected left to
# right, "left" and "right" swapped in its instruction), for the first decision, which is mostly a choice of
# direction and where the planner is weakest: a fine-tune of the committed planner at one budget (DUET's recipe,
# one epoch of R2R train at batch 64, lr 1e-4 with a 25-update warm-up and cosine decay) with half the episodes
# reflected, against the same fine-tune without. Each judged by `study planner --max-steps 1`
# (results/first_step_runs.sh), by SR / SPL on the fixed 300-episode subsets validated after the epoch, and by the
# neural agent's SR / SPL on the whole splits (`compare`).
# usage: bash results/mirror.sh [RUNS_DIR]   (writes results/mirror.{md,json}; about 50 min)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
runs=${1:-runs/mirror}
common=(recipe=duet epochs=1 lr=0.0001 warmup_steps=25 val_episodes=300 val_full_at_end=false
        model.text_adapter_layers=1)
first_step_run "$runs" committed
first_step_run "$runs" plain configs/default.yaml "${common[@]}" mirror_prob=0
first_step_run "$runs" mirror configs/default.yaml "${common[@]}" mirror_prob=0.5
names="committed plain mirror"
# shellcheck disable=SC2086
whole_splits "$runs" $names
python "$(dirname "$0")/first_step_table.py" "$runs" results/mirror "mirror_prob:mirrored share" $names
