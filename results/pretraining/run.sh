#!/usr/bin/env bash
# Pre-training, measured: the pre-training tasks (MLM, SAP, MRC, DP) for PRETRAIN_STEPS batches of 32, then the
# ablation's fine-tuning budget (100 updates of batch 32 on the same 3,200 train instructions, same seed) from its
# weights, against the same budget from scratch at the same commit. Metrics on the fixed 300-episode subsets.
# usage: bash results/pretraining.sh [RUNS_DIR] [PRETRAIN_STEPS]   (writes OUT.md and OUT.json,
#        OUT=${PRETRAINING_OUT:-results/pretraining})
set -euo pipefail
runs=${1:-runs/pretraining}
steps=${2:-300}
out=${PRETRAINING_OUT:-results/pretraining}
budget="batch_size=32 lr=0.0003 epochs=1 train_episodes=3200 warmup_steps=20 val_episodes=300 val_full_at_end=false checkpoint_every=100"
mkdir -p "$runs"
if [ ! -f "$runs/pretrain/seconds" ]; then
  start=$(date +%s)
  stratxplore pretrain --config configs/default.yaml --out "$runs/pretrain" --force --quiet \
    --set pretrain_steps="$steps" batch_size=32 lr=0.0003 warmup_steps=200 checkpoint_every=100 model.mrc_classes=1091 > "$runs/pretrain.json"
  echo $(( $(date +%s) - start )) > "$runs/pretrain/seconds"
fi
source "$(dirname "$0")/budget_run.sh"
for name in scratch pretrained; do
  init=()
  [ "$name" = pretrained ] && init=(--init "$runs/pretrain/last.pt")
  # shellcheck disable=SC2086
  budget_run "$runs/$name" "${init[@]}" --set $budget
done
python - "$runs" "$steps" "$out" <<'PY'
import json, sys
from pathlib import Path
runs, steps, out = Path(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
pre_minutes = round(int((runs / "pretrain" / "seconds").read_text()) / 60, 1)
rows = {}
for name in ("scratch", "pretrained"):
    last = json.loads((runs / name / "val_history.json").read_text())[-1]
    rows[name] = {**{k: round(v, 2) for k, v in last.items() if k != "epoch"},
                  "auc_on_course": json.loads((runs / name / "confidence.json").read_text())["auc_on_course"],
                  "fine_tune_minutes": round(int((runs / name / "seconds").read_text()) / 60, 1),
                  "pretrain_steps": steps if name == "pretrained" else 0,
                  "pretrain_minutes": pre_minutes if name == "pretrained" else 0.0}
lines = ["| run | pre-training | val_seen SR | val_seen SPL | val_unseen SR | val_unseen SPL | confidence AUC |",
         "|---|---|---:|---:|---:|---:|---:|"]
for name, r in rows.items():
    pre = f"{r['pretrain_steps']} batches, {r['pretrain_minutes']} min" if r["pretrain_steps"] else "none"
    lines.append(f"| {name} | {pre} | {r['val_seen_sr']} | {r['val_seen_spl']} | {r['val_unseen_sr']} | "
                 f"{r['val_unseen_spl']} | {r['auc_on_course']} |")
Path(out + ".md").write_text("\n".join(lines) + "\n")
Path(out + ".json").write_text(json.dumps(rows, indent=2) + "\n")
print("\n".join(lines))
PY
