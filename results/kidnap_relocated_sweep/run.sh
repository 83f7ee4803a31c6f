#!/bin/bash
# Does a switch that knows it was moved buy robustness to Close kidnaps? An agent can tell that it was relocated:
# it stands where its last move did not take it. With --relocated-threshold T (not the paper's) the switch reads
# c_thresh T from then on, and with --relocated-stop-threshold P it stops where it fires and the planner's stop
# probability is at least P (a Close landing is often within reach of the goal, where every move looks wrong).
# Before a relocation nothing changes, so the SR without a kidnap is the chosen switch's. The rows of STAY are the
# same with --no-relocated-explores: where the switch fires after the jump and does not stop, the planner acts, so
# they measure the stop without the explorations (c_thresh 1.0 always fires: a stop rule on P(stop) alone).
# stratxplore on val_seen (where a choice may be made), Close only, seeds 0-2, beside the planner alone and the
# chosen switch; the row with the smallest loss is written into the recovery section of results/checkpoints/default.settings.json, which
# every later run reads; results/kidnap_return_sweep.sh then weighs walking back after a relocation against it.
# -> results/kidnap_relocated_sweep.{md,json} (about 1 min per run on 2 AVX2 cores, 2.3 for the two agents of the
# base; 20.2 min of study for the 21 runs, the sum of their wall-time lines)
set -euo pipefail
export GRID=${GRID:-"0.3:- 0.3:0.02 0.3:0.05 0.3:0.1 0.5:- 0.5:0.02 0.5:0.05 0.5:0.1 0.7:- 0.7:0.02 0.7:0.05 0.7:0.1"}
export STAY=${STAY:-"0.3:0.02 0.3:0.05 0.5:0.02 0.5:0.05 0.7:0.02 0.7:0.05 1.0:0.02 1.0:0.05"}
CHECKPOINT=results/checkpoints/default.weights.pt
close_run() {  # close_run DIR FLAGS...
  [ -f "runs/relocated_sweep/$1/kidnap.json" ] || stratxplore study kidnap --checkpoint $CHECKPOINT \
    --split val_seen --seeds 0 1 2 --scenarios close --quiet --out "runs/relocated_sweep/$1" "${@:2}"
}
# the planner alone and the switch as saved, with no relocated settings whatever the file holds
close_run base --agents neural stratxplore --relocated-threshold none --relocated-stop-threshold none \
  --relocated-explores --relocated-return-steps 0
for row in $GRID; do
  t=${row%:*} s=${row#*:}
  close_run "c${t}_stop$s" --agents stratxplore --relocated-threshold "$t" \
    --relocated-stop-threshold "$([ "$s" = - ] && echo none || echo "$s")" --relocated-explores \
    --relocated-return-steps 0
done
for row in $STAY; do
  close_run "c${row%:*}_stop${row#*:}_stay" --agents stratxplore --relocated-threshold "${row%:*}" \
    --relocated-stop-threshold "${row#*:}" --no-relocated-explores --relocated-return-steps 0
done
python - <<'PY'
import json
import os
from pathlib import Path

from stratxplore.agents.recovery_agent import save_recovery_settings, split_settings
from stratxplore.data.io import read_beside, read_provenance
from stratxplore.experiments.kidnap import write_close_sweep
from stratxplore.recovery import RecoveryConfig

checkpoint = Path("results/checkpoints/default.weights.pt")
base = json.loads(Path("runs/relocated_sweep/base/kidnap.json").read_text())
rows = [("neural (no switch)", base["results"]["neural"]),
        ("stratxplore, as calibrated, no relocated settings", base["results"]["stratxplore"])]
grid = [(*row.split(":"), True) for row in os.environ["GRID"].split()]
grid += [(*row.split(":"), False) for row in os.environ["STAY"].split()]
for t, s, explores in grid:
    name = f"stratxplore, relocated: c_thresh {t}" + ("" if s == "-" else f", stop at P(stop) >= {s}")
    name += "" if explores else ", else the planner acts"
    rows.append((name, json.loads(Path(f"runs/relocated_sweep/c{t}_stop{s}{'' if explores else '_stay'}"
                                       "/kidnap.json").read_text())["results"]["stratxplore"]))
# The smallest loss; ties: the lower threshold, then no stop (the grid's order).
best = max(range(len(grid)), key=lambda i: rows[2 + i][1]["scenarios"]["close"]["d_sr"]["mean"])
t, s, explores = grid[best]
text = write_close_sweep("results/kidnap_relocated_sweep", "The switch after a relocation (`--relocated-threshold`, "
                         "`--relocated-stop-threshold`, `--no-relocated-explores`: else the planner acts; not the "
                         "paper's)", rows, 2 + best, grid[best])
saved = read_provenance(checkpoint, "recovery")
settings = {**read_beside(checkpoint, "recovery"), "relocated_threshold": float(t),
            "relocated_stop_threshold": None if s == "-" else float(s), "relocated_explores": explores,
            "relocated_return_steps": 0}  # measured without a return: results/kidnap_return_sweep.sh comes next
own, relocation = split_settings(settings)
save_recovery_settings(checkpoint, RecoveryConfig(**own), relocation, **{
    **saved, "relocated_chosen_on": "val_seen Close kidnaps, seeds 0-2 (results/kidnap_relocated_sweep.sh)"})
print(text, end="")
PY
