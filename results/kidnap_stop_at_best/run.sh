#!/bin/bash
# DUET's end at the step limit (--stop-at-best: an episode that reaches --max-steps ends at the visited node where
# the planner's stop probability was highest) against Close kidnaps: after a kidnap more episodes run to the
# limit, and the node it landed on, often near the goal, is one of those it may end at. The planner alone and
# stratxplore (the chosen switch), each with the option, Close only, seeds 0-2, on val_seen and val_unseen, beside
# the rows without it (results/kidnap_val_seen.json, results/kidnap_without_opening_prior.json). Without the opening
# prior (`--opening-prior 0`), as those rows: the study came before it.
# -> results/kidnap_stop_at_best.{md,json} (about 4 min on val_seen and 6 on val_unseen, on 2 cores with bfloat16)
set -euo pipefail
for split in val_seen val_unseen; do
  out=runs/stop_at_best_$split
  [ -f "$out/kidnap.json" ] || stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt \
    --split "$split" --seeds 0 1 2 --agents neural stratxplore --scenarios close --quiet --out "$out" --stop-at-best \
    --opening-prior 0 --relocated-threshold none --relocated-stop-threshold none --relocated-return-steps 0
done
python - <<'PY'
import json
from pathlib import Path

from stratxplore.data.io import atomic_write, write_json_atomic
from stratxplore.experiments.kidnap import close_sweep_table

lines = ["DUET's end at the step limit (`--stop-at-best`) against Close kidnaps, seeds 0, 1, 2. Each table's loss "
         "ratio is against the planner alone of the same table.", ""]
result = {}
without_prior = {"val_seen": "results/kidnap_val_seen.json", "val_unseen": "results/kidnap_without_opening_prior.json"}
for split, plain in without_prior.items():
    without = json.loads(Path(plain).read_text())["results"]
    with_best = json.loads(Path(f"runs/stop_at_best_{split}/kidnap.json").read_text())["results"]
    result[split] = {}
    for label, runs in (("without the option", without), ("with --stop-at-best", with_best)):
        table, rows = close_sweep_table([(agent, runs[agent]) for agent in ("neural", "stratxplore")])
        lines += [f"{split}, {label}:", "", *table, ""]
        result[split][label] = rows
atomic_write(Path("results/kidnap_stop_at_best.md"), lambda f: f.write("\n".join(lines)))
write_json_atomic(Path("results/kidnap_stop_at_best.json"), result, indent=2)
print("\n".join(lines))
PY
