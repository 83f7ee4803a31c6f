#!/usr/bin/env bash
# A planner fine-tune made ready to replace the committed checkpoint, and measured as the committed one is: its
# confidence head retrained alone on the frozen planner (stage 8's recipe, results/README.md), the switch calibrated
# on val_seen and saved beside it, neural and stratxplore on both whole splits (evaluate_default.sh), and the
# planner and confidence studies. The view features and text layer are the fine-tune's own (read from its
# config.yaml). Each step is skipped where its output is there, so an interrupted run goes on where it stopped.
# Installing it (the copies into checkpoints/, then the tables that read the checkpoint) is results/README.md's.
# usage: bash results/candidate.sh RUN_DIR [OUT_DIR]   (RUN_DIR holds best.weights.pt and config.yaml; OUT_DIR
# defaults to RUN_DIR_candidate; about 65 min on 2 AVX2 cores)
set -euo pipefail
run=${1:?usage: bash results/candidate.sh RUN_DIR [OUT_DIR]}
out=${2:-${run%/}_candidate}
[ -f "$run/best.weights.pt" ] && [ -f "$run/config.yaml" ] || {
  echo "candidate.sh: $run has no best.weights.pt and config.yaml (a finished training run)" >&2; exit 2; }
read -r view_objects adapter < <(python -c "import sys, yaml; c = yaml.safe_load(open(sys.argv[1]))
print(c.get('view_objects', 'annotated'), c['model']['text_adapter_layers'])" "$run/config.yaml")
head=$out/head
ckpt=$head/best.weights.pt
mkdir -p "$out"
if [ ! -f "$ckpt" ]; then
  start=$(date +%s)
  stratxplore train --config configs/default.yaml --out "$head" --force --quiet --init "$run/best.weights.pt" \
    --set batch_size=32 trainable=confidence epochs=1 lr=0.001 warmup_steps=10 val_episodes=100 \
    val_full_at_end=false confidence_target=remaining recipe=on_policy train_episodes=14000 "val_splits=[val_seen]" \
    model.text_adapter_layers="$adapter" view_objects="$view_objects" > "$out/head.log" 2>&1
  echo $(( $(date +%s) - start )) > "$out/head_seconds"
fi
[ -f "$head/best.settings.json" ] || stratxplore study recovery --calibrate --checkpoint "$ckpt" --quiet \
  --switch-candidates unvisited --out "$out/recovery_calibration_unvisited" > /dev/null
[ -f "$out/default/stratxplore_val_unseen_metrics.json" ] || bash "$(dirname "$0")/evaluate_default.sh" "$ckpt" \
  "$out/default"
[ -f "$out/studies/planner_val_unseen.json" ] || { mkdir -p "$out/studies"; stratxplore study planner --quiet \
  --checkpoint "$ckpt" --split val_unseen --json "$out/studies/planner_val_unseen.json" \
  > "$out/studies/planner_val_unseen.md"; }
for split in val_seen val_unseen; do
  [ -f "$out/studies/confidence_$split.json" ] || stratxplore study confidence --quiet --checkpoint "$ckpt" \
    --split "$split" --json "$out/studies/confidence_$split.json" --png "$out/studies/confidence_$split.png" \
    > "$out/studies/confidence_$split.md"
done
echo "candidate $run -> $out"
