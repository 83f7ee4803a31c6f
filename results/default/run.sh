#!/usr/bin/env bash
# Evaluate a trained planner, alone (neural) and wrapped by the recovery module (stratxplore), on both val splits.
# usage: bash results/evaluate_default.sh [CHECKPOINT] [OUT_DIR] [AGENT FLAGS...]   (e.g. --mirror-ensemble)
set -euo pipefail
ckpt=${1:-results/checkpoints/default.weights.pt}
out=${2:-results/default}
mkdir -p "$out"
for agent in neural stratxplore; do
  for split in val_seen val_unseen; do
    stratxplore run --agent "$agent" --checkpoint "$ckpt" --split "$split" --out "$out/${agent}_${split}.json" --quiet \
      --max-steps 15 "${@:3}" | tail -n 1
    stratxplore evaluate --split "$split" "$out/${agent}_${split}.json" --json --require-all \
      > "$out/${agent}_${split}_metrics.json"
    echo "$agent $split $(cat "$out/${agent}_${split}_metrics.json")"
  done
done
