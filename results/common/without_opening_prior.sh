#!/usr/bin/env bash
# The committed planner without the opening prior (`--opening-prior 0`; the default runs with the BETA saved beside
# the checkpoint, the policy section of results/checkpoints/default.settings.json): neural and stratxplore on both whole splits, and the
# planner and confidence studies of val_unseen. What opening_prior.sh and mirror_ensemble.sh compare against; each
# part is skipped when its file is there.
# usage: bash results/without_opening_prior.sh [OUT_DIR]   (default runs/without_opening_prior; about 10 min on 2
# AVX2 cores)
set -euo pipefail
out=${1:-runs/without_opening_prior}
ckpt=results/checkpoints/default.weights.pt
mkdir -p "$out"
[ -f "$out/stratxplore_val_unseen_metrics.json" ] || \
  bash "$(dirname "$0")/evaluate_default.sh" "$ckpt" "$out" --opening-prior 0
[ -f "$out/planner_val_unseen.json" ] || stratxplore study planner --checkpoint "$ckpt" --split val_unseen \
  --opening-prior 0 --quiet --json "$out/planner_val_unseen.json" > /dev/null
[ -f "$out/confidence_val_unseen.json" ] || stratxplore study confidence --checkpoint "$ckpt" --split val_unseen \
  --opening-prior 0 --quiet --json "$out/confidence_val_unseen.json" > /dev/null
