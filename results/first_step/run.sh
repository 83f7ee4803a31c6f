#!/usr/bin/env bash
# Does weighting the first decision's action loss raise first-step accuracy? Three fine-tunes of the committed
# planner at one budget (DUET's recipe, 4,800 train instructions = 150 updates, ~7 min each), differing only in
# first_step_weight and lr; each judged by `study planner --max-steps 1` (results/first_step_runs.sh) and by SR on
# 300 val_seen episodes validated at the end of the run. The committed checkpoint is the first row.
# usage: bash results/first_step.sh [RUNS_DIR]   (writes results/first_step.{md,json})
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
runs=${1:-runs/first_step}
common=(batch_size=32 trainable=all recipe=duet epochs=1 warmup_steps=20 train_episodes=4800 confidence_target=remaining
        "val_splits=[val_seen]" val_episodes=300 val_full_at_end=false)
config=results/checkpoints/default.yaml
names="committed w1_lr5e-5 w3_lr5e-5 w10_lr1e-4"
first_step_run "$runs" committed
first_step_run "$runs" w1_lr5e-5 $config "${common[@]}" first_step_weight=1 lr=0.00005
first_step_run "$runs" w3_lr5e-5 $config "${common[@]}" first_step_weight=3 lr=0.00005
first_step_run "$runs" w10_lr1e-4 $config "${common[@]}" first_step_weight=10 lr=0.0001
python - "$runs" $names <<'PY'
import json, sys
from pathlib import Path
runs, names = Path(sys.argv[1]), sys.argv[2:]
rows, lines = {}, ["| run | first_step_weight | lr | train first step | val_seen first step | val_unseen first step "
                   "| val_unseen first step, right node behind | val_seen SR (300) |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
for name in names:
    seen, unseen = (json.loads((runs / name / f"first_{s}.json").read_text()) for s in ("val_seen", "val_unseen"))
    history = runs / name / "val_history.json"
    sr = round(json.loads(history.read_text())[-1]["val_seen_sr"], 2) if history.is_file() else None
    weight, lr = ("", "") if name == "committed" else (name[1:].split("_lr")[0], name.split("_lr")[1])
    rows[name] = {"first_step_weight": weight, "lr": lr,
                  "train_first_step": seen["teacher_forced_accuracy"]["train"]["accuracy"],
                  "val_seen_first_step": seen["first_step"]["accuracy"],
                  "val_unseen_first_step": unseen["first_step"]["accuracy"],
                  "val_unseen_behind": unseen["by_direction"]["behind"]["accuracy"], "val_seen_sr_300": sr}
    lines.append(f"| {name} | " + " | ".join("" if v is None else str(v) for v in rows[name].values()) + " |")
Path("results/first_step.json").write_text(json.dumps(rows, indent=2) + "\n")
Path("results/first_step.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
PY
