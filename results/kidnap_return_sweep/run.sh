#!/bin/bash
# Does walking back after a relocation buy robustness to Close kidnaps? With --relocated-return-steps N (not the
# paper's) an agent that finds itself where its last move did not take it walks back there: by its known route
# where it has one, else by at most N moves toward it in a straight line until it knows one; back there it goes on
# as if it had not been moved. Where it does not get back, the switch reads its settings after a relocation: those
# of results/kidnap_relocated_sweep.sh (c_thresh 0.5, stop at P(stop) >= 0.02), or none ("plain").
# stratxplore on val_seen (where a choice may be made), Close only, seeds 0-2, beside the planner alone and the
# switch without a return (results/kidnap_relocated_sweep.sh's runs, rerun here if missing); the row with the
# smallest loss is written into the recovery section of results/checkpoints/default.settings.json; results/kidnap_return_gate.sh then
# chooses where to walk back (`stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt` then
# regenerates results/kidnap.md on val_unseen).
# -> results/kidnap_return_sweep.{md,json} (about 1 min per run on 2 AVX2 cores)
set -euo pipefail
export GRID=${GRID:-"1:0.5:0.02 2:0.5:0.02 3:0.5:0.02 1:none:none 2:none:none 3:none:none"}
CHECKPOINT=results/checkpoints/default.weights.pt
close_run() {  # close_run DIR FLAGS...
  [ -f "$1/kidnap.json" ] || stratxplore study kidnap --checkpoint $CHECKPOINT \
    --split val_seen --seeds 0 1 2 --scenarios close --quiet --out "$1" "${@:2}"
}
close_run runs/relocated_sweep/base --agents neural stratxplore --relocated-threshold none \
  --relocated-stop-threshold none --relocated-explores --relocated-return-steps 0
close_run runs/relocated_sweep/c0.5_stop0.02 --agents stratxplore --relocated-threshold 0.5 \
  --relocated-stop-threshold 0.02 --relocated-explores --relocated-return-steps 0
for row in $GRID; do
  IFS=: read -r n t s <<< "$row"
  close_run "runs/return_sweep/ret${n}$([ "$t" = none ] && echo _plain)" --agents stratxplore \
    --relocated-threshold "$t" --relocated-stop-threshold "$s" --relocated-explores --relocated-return-steps "$n" \
    --relocated-return-threshold 1.0
done
python - <<'PY'
import json
import os
from pathlib import Path

from stratxplore.agents.recovery_agent import save_recovery_settings, split_settings
from stratxplore.data.io import read_beside, read_provenance
from stratxplore.experiments.kidnap import write_close_sweep
from stratxplore.recovery import RecoveryConfig


def entry(folder):
    return json.loads(Path(folder, "kidnap.json").read_text())["results"]["stratxplore"]


checkpoint = Path("results/checkpoints/default.weights.pt")
base = json.loads(Path("runs/relocated_sweep/base/kidnap.json").read_text())
rows = [("neural (no switch)", base["results"]["neural"]),
        ("stratxplore, no relocated settings, no return", base["results"]["stratxplore"]),
        ("stratxplore, c_thresh 0.5 and stop at 0.02 after a relocation, no return",
         entry("runs/relocated_sweep/c0.5_stop0.02"))]
grid = [row.split(":") for row in os.environ["GRID"].split()]
for n, t, s in grid:
    after = "no relocated settings" if t == "none" else f"else c_thresh {t} and stop at {s}"
    rows.append((f"stratxplore, return in at most {n} move{'' if n == '1' else 's'}, {after}",
                 entry(f"runs/return_sweep/ret{n}{'_plain' if t == 'none' else ''}")))
# The smallest loss; ties: the grid's order (fewer moves first).
best = max(range(len(grid)), key=lambda i: rows[3 + i][1]["scenarios"]["close"]["d_sr"]["mean"])
n, t, s = grid[best]
text = write_close_sweep("results/kidnap_return_sweep", "Walking back after a relocation "
                         "(`--relocated-return-steps N`; not the paper's)", rows, 3 + best, grid[best])
saved = read_provenance(checkpoint, "recovery")
settings = {**read_beside(checkpoint, "recovery"), "relocated_return_steps": int(n),
            "relocated_threshold": None if t == "none" else float(t),
            "relocated_stop_threshold": None if s == "none" else float(s), "relocated_explores": True,
            "relocated_return_threshold": 1.0}  # wherever it can: results/kidnap_return_gate.sh comes next
own, relocation = split_settings(settings)
save_recovery_settings(checkpoint, RecoveryConfig(**own), relocation, **{
    **saved, "relocated_chosen_on": "val_seen Close kidnaps, seeds 0-2 (results/kidnap_return_sweep.sh)"})
print(text, end="")
PY
