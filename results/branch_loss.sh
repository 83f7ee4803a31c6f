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
runs=${1:-runs/branch_loss}
common=(recipe=duet epochs=1 lr=0.0001 warmup_steps=25 val_episodes=300 val_full_at_end=false
        model.text_adapter_layers=1 mirror_prob=0.5 seed=1)
names="committed branch0.5"
first_step_run "$runs" committed
first_step_run "$runs" branch0.5 configs/default.yaml "${common[@]}" branch_weight=0.5
if [ "${CONTROL:-0}" = 1 ]; then
  first_step_run "$runs" plain configs/default.yaml "${common[@]}" branch_weight=0
  names="committed plain branch0.5"
fi
# shellcheck disable=SC2086
whole_splits "$runs" $names
# shellcheck disable=SC2086
python "$(dirname "$0")/first_step_table.py" "$runs" results/branch_loss "branch_weight:branch weight" $names
