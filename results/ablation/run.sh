#!/usr/bin/env bash
# The learning levers at one equal budget: 100 updates of batch 32 (3,200 train instructions, the same ones and the
# same seed in every run; a 20-update warm-up, then the cosine decay), validated on the fixed 300-episode subsets of
# val_seen and val_unseen; the recovery confidence judged on the val_unseen subset. One run per lever, each changing
# one thing from the base.
# usage: bash results/ablation.sh [RUNS_DIR [LEVER ...]]   (all levers by default; writes OUT.md and OUT.json,
#        OUT=${ABLATION_OUT:-results/ablation}, from every run in RUNS_DIR)
set -euo pipefail
runs=${1:-runs/ablation}
out=${ABLATION_OUT:-results/ablation}
budget="batch_size=32 lr=0.0003 epochs=1 train_episodes=3200 warmup_steps=20 val_episodes=300 val_full_at_end=false checkpoint_every=100"
declare -A levers=(
  [base]=""
  [legacy_inputs]="model.geometry=false model.revisit=false model.confidence_input=local"
  [paper_target]="confidence_target=paper"
  [duet_recipe]="recipe=duet"
  [object_tokens]="model.local_branch=objects"
)
names=("${@:2}")
[ ${#names[@]} -gt 0 ] || names=(base legacy_inputs paper_target duet_recipe object_tokens)
source "$(dirname "$0")/budget_run.sh"
for name in "${names[@]}"; do
  # shellcheck disable=SC2086
  budget_run "$runs/$name" --set $budget ${levers[$name]}
done
python - "$runs" "$out" <<'PY'
import json, sys
from pathlib import Path
runs, out = Path(sys.argv[1]), sys.argv[2]
rows = {}
for run in sorted(p for p in runs.iterdir() if (p / "val_history.json").is_file()):
    last = json.loads((run / "val_history.json").read_text())[-1]
    rows[run.name] = {**{k: round(v, 2) for k, v in last.items() if k != "epoch"},
                      "auc_on_course": json.loads((run / "confidence.json").read_text())["auc_on_course"],
                      "minutes": round(int((run / "seconds").read_text()) / 60, 1)}
lines = ["| run | val_seen SR | val_seen SPL | val_unseen SR | val_unseen SPL | val_unseen TL | confidence AUC | minutes |",
         "|---|---:|---:|---:|---:|---:|---:|---:|"]
for name, r in rows.items():
    lines.append(f"| {name} | {r['val_seen_sr']} | {r['val_seen_spl']} | {r['val_unseen_sr']} | {r['val_unseen_spl']} | "
                 f"{r['val_unseen_tl']} | {r['auc_on_course']} | {r['minutes']} |")
Path(out + ".md").write_text("\n".join(lines) + "\n")
Path(out + ".json").write_text(json.dumps(rows, indent=2) + "\n")
print("\n".join(lines))
PY
