#!/usr/bin/env bash
# Is the local branch (one layer) too shallow to bind the instruction's directions to the candidates at the first
# decision, where the planner is least accurate? Two fine-tunes of the committed planner at one budget (DUET's
# recipe, two epochs of R2R train, lr 7e-5 with a 50-update warm-up and cosine decay), differing only in its depth:
# one layer as committed, or two (the second grown near the identity: `load_matching_weights`). Each judged by
# `study planner --max-steps 1` (results/first_step_runs.sh) and by SR / SPL on the fixed 300-episode subsets
# validated after the last epoch. The committed checkpoint is the first row.
# usage: bash results/local_depth.sh [RUNS_DIR]   (writes results/local_depth.{md,json}; about 2 h)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
runs=${1:-runs/local_depth}
common=(recipe=duet epochs=2 lr=0.00007 warmup_steps=50 val_episodes=300 val_full_at_end=false)
names="committed local1 local2"
first_step_run "$runs" committed
first_step_run "$runs" local1 configs/default.yaml "${common[@]}" model.local_layers=1
first_step_run "$runs" local2 configs/default.yaml "${common[@]}" model.local_layers=2
python - "$runs" $names <<'PY'
import json, sys
from pathlib import Path

import yaml

runs, names = Path(sys.argv[1]), sys.argv[2:]
rows = {}
lines = ["| run | local layers | train first step | val_seen first step | val_unseen first step | val_seen SR / SPL (300) "
         "| val_unseen SR / SPL (300) |", "|---|---:|---:|---:|---:|---:|---:|"]
for name in names:
    seen, unseen = (json.loads((runs / name / f"first_{s}.json").read_text()) for s in ("val_seen", "val_unseen"))
    config = runs / name / "config.yaml"  # the committed row: the checkpoint's own configuration
    config = config if config.is_file() else Path("results/checkpoints/default.yaml")
    layers = yaml.safe_load(config.read_text())["model"]["local_layers"]
    history = runs / name / "val_history.json"
    last = json.loads(history.read_text())[-1] if history.is_file() else {}
    rows[name] = {"local_layers": layers,
                  "train_first_step": seen["teacher_forced_accuracy"]["train"]["accuracy"],
                  "val_seen_first_step": seen["first_step"]["accuracy"],
                  "val_unseen_first_step": unseen["first_step"]["accuracy"],
                  **{f"{s}_{m}_300": round(last[f"{s}_{m}"], 2) if last else None
                     for s in ("val_seen", "val_unseen") for m in ("sr", "spl")}}
    r = rows[name]
    pair = lambda s: "" if r[f"{s}_sr_300"] is None else f"{r[f'{s}_sr_300']} / {r[f'{s}_spl_300']}"
    lines.append(f"| {name} | {layers} | {r['train_first_step']} | {r['val_seen_first_step']} | "
                 f"{r['val_unseen_first_step']} | {pair('val_seen')} | {pair('val_unseen')} |")
Path("results/local_depth.json").write_text(json.dumps(rows, indent=2) + "\n")
Path("results/local_depth.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
PY
