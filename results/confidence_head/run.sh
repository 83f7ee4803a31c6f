#!/usr/bin/env bash
# The recovery-confidence head trained alone on the frozen stage-3 planner (`trainable=confidence`: every other
# weight stays bit-equal, so the planner's results do not move), one run per choice, each judged by
# `study confidence` on the whole of val_seen (where the choice is made; val_unseen is reported for the chosen one
# in studies/). Runs: the target (remaining vs the progress default) at 4,800 train instructions of on-policy
# rollouts (a greedy and a sampled one per batch), the rollouts (DUET's teacher-forced + sampled instead), and the
# chosen pair on the whole train split (14,000 instructions; the committed head).
# usage: INIT=STAGE3_WEIGHTS bash results/confidence_head.sh [RUNS_DIR]   (writes results/confidence_head.{md,json})
#   STAGE3_WEIGHTS: stage 3's best.weights.pt (or: git show 4d1a7e0:results/checkpoints/default.weights.pt > F)
set -euo pipefail
runs=${1:-runs/confidence_head}
init=${INIT:-runs/duet_ft2/best.weights.pt}
common="batch_size=32 trainable=confidence epochs=1 lr=0.001 warmup_steps=10 val_episodes=100 val_full_at_end=false"
declare -A runs_of=(
  [remaining_on_policy_4800]="confidence_target=remaining recipe=on_policy train_episodes=4800"
  [progress_on_policy_4800]="confidence_target=progress recipe=on_policy train_episodes=4800"
  [remaining_duet_4800]="confidence_target=remaining recipe=duet train_episodes=4800"
  [remaining_on_policy_14000]="confidence_target=remaining recipe=on_policy train_episodes=14000"
)
for name in remaining_on_policy_4800 progress_on_policy_4800 remaining_duet_4800 remaining_on_policy_14000; do
  dir=$runs/$name
  if [ ! -f "$dir/best.weights.pt" ]; then
    start=$(date +%s)
    # shellcheck disable=SC2086
    stratxplore train --config configs/default.yaml --out "$dir" --force --quiet --init "$init" \
      --set $common ${runs_of[$name]} "val_splits=[val_seen]" > /dev/null
    echo $(( $(date +%s) - start )) > "$dir/seconds"
  fi
  [ -f "$dir/conf_val_seen.json" ] || stratxplore study confidence --checkpoint "$dir/best.weights.pt" \
    --split val_seen --quiet --json "$dir/conf_val_seen.json" > /dev/null
done
python - "$runs" <<'PY'
import json, sys
from pathlib import Path
import yaml
runs = Path(sys.argv[1])
rows, lines = {}, ["| run | target | rollouts | train instructions | val_seen AUC | best F1 (off course) | at threshold | minutes |",
                   "|---|---|---|---:|---:|---:|---:|---:|"]
for run in sorted(p for p in runs.iterdir() if (p / "conf_val_seen.json").is_file()):
    cfg = yaml.safe_load((run / "config.yaml").read_text())
    conf = json.loads((run / "conf_val_seen.json").read_text())
    rows[run.name] = {"confidence_target": cfg["confidence_target"], "recipe": cfg["recipe"],
                      "train_episodes": cfg["train_episodes"], "auc_on_course": conf["auc_on_course"],
                      "best_f1_off_course": conf["best_f1_off_course"], "best_threshold": conf["best_threshold"],
                      "minutes": round(int((run / "seconds").read_text()) / 60, 1) if (run / "seconds").is_file() else None}
    r = rows[run.name]
    lines.append(f"| {run.name} | {r['confidence_target']} | {r['recipe']} | {r['train_episodes']} | {r['auc_on_course']} | "
                 f"{r['best_f1_off_course']} | {r['best_threshold']} | {r['minutes']} |")
Path("results/confidence_head.json").write_text(json.dumps(rows, indent=2) + "\n")
Path("results/confidence_head.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
PY
