#!/bin/bash
# Can the switch's threshold or its frontier choice buy robustness to Close kidnaps? stratxplore on val_seen
# (where a choice may be made), Close only, seeds 0-2: c_thresh 0.1 to 0.7 over unvisited candidates (the rest of
# the switch as chosen), beside the planner alone and the chosen switch (c_thresh 0.0) of
# results/kidnap_val_seen.json; then the other frontier choices (nearest, confidence, planner) at c_thresh 0.3 and 0.5.
# Without the opening prior (`--opening-prior 0`), as kidnap_val_seen.json: the sweep came before it.
# -> results/kidnap_close_sweep.{md,json} (1.3 to 1.6 min per run on 2 AVX2 cores; 18 min for the 13 runs)
set -e
close_run() {  # close_run DIR FLAGS...
  [ -f "runs/close_sweep/$1/kidnap.json" ] && return
  stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt --split val_seen --seeds 0 1 2 \
    --agents stratxplore --scenarios close --quiet --out "runs/close_sweep/$1" --opening-prior 0 \
    --relocated-threshold none --relocated-stop-threshold none --relocated-return-steps 0 "${@:2}"
}
# the runs, named once here and read by the table below
export THRESHOLDS="0.1 0.2 0.3 0.4 0.5 0.6 0.7" FRONTIERS="nearest confidence planner" FRONTIER_THRESHOLDS="0.3 0.5"
for t in $THRESHOLDS; do close_run "c$t" --confidence-threshold $t; done
for f in $FRONTIERS; do
  for t in $FRONTIER_THRESHOLDS; do close_run "${f}_c$t" --confidence-threshold $t --frontier-choice $f; done
done
python - <<'PY'
import json
import os
from pathlib import Path

from stratxplore.data.io import atomic_write, write_json_atomic
from stratxplore.experiments.kidnap import close_sweep_table

seen = json.loads(Path("results/kidnap_val_seen.json").read_text())
base = seen["results"]
rows = [("neural (no switch)", base["neural"]), ("stratxplore, c_thresh 0.0 (chosen)", base["stratxplore"])]
for t in os.environ["THRESHOLDS"].split():
    rows.append((f"stratxplore, c_thresh {t}",
                 json.loads(Path(f"runs/close_sweep/c{t}/kidnap.json").read_text())["results"]["stratxplore"]))
for f in os.environ["FRONTIERS"].split():
    for t in os.environ["FRONTIER_THRESHOLDS"].split():
        rows.append((f"stratxplore, c_thresh {t}, {f} frontier",
                     json.loads(Path(f"runs/close_sweep/{f}_c{t}/kidnap.json").read_text())["results"]["stratxplore"]))
planner = base["neural"]["scenarios"]["close"]["d_sr"]["mean"]
kidnapped = sorted({n for _, r in rows for n in r["scenarios"]["close"]["kidnapped"]})
table, rows_json = close_sweep_table(rows)
lines = [f"Close kidnaps on val_seen (seeds 0, 1, 2; {', '.join(map(str, kidnapped))} of {seen['episodes']:,} "
         "episodes kidnapped per run) against the switch's threshold and frontier choice. The issue's target, "
         f"a loss at most two thirds of the planner's, is {2 * planner / 3:+.2f} SR. The loss is against each "
         "agent's own SR without a kidnap; the last column is the SR with the kidnap.", "", *table]
atomic_write(Path("results/kidnap_close_sweep.md"), lambda f: f.write("\n".join(lines) + "\n"))
write_json_atomic(Path("results/kidnap_close_sweep.json"), rows_json, indent=2)
print("\n".join(lines))
PY
