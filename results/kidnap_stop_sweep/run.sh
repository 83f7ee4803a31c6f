#!/bin/bash
# Does stopping, where every way on looks wrong, buy robustness to Close kidnaps? Almost half the episodes a Close
# kidnap costs the planner landed within 3 m of the goal and walked on (README, "What a Close kidnap breaks"), and
# a planner that has arrived finds every move wrong, as one that is lost does. With --stop-threshold P (not the
# paper's) the switch, where it fires, stops when the planner's stop probability is at least P, else explores.
# stratxplore on val_seen (where a choice may be made), Close only, seeds 0-2, the chosen switch's other settings,
# beside the planner alone and the chosen switch (c_thresh 0.0) of results/kidnap_val_seen.json; then the rows
# picked there (UNSEEN: c_thresh:P) on val_unseen, beside results/kidnap_without_opening_prior.json's. Without the
# opening prior (`--opening-prior 0`), as those rows: the sweep came before it.
# -> results/kidnap_stop_sweep.{md,json} (2.4 min per val_seen run, 4.3 per val_unseen run, on 2 AVX2 cores; 38 min)
set -euo pipefail
export THRESHOLDS=${THRESHOLDS:-"0.0 0.3 0.5"} STOPS=${STOPS:-"0.05 0.1 0.2 0.3"} UNSEEN=${UNSEEN:-"0.3:0.05 0.5:0.05"}
close_run() {  # close_run SPLIT C_THRESH P
  local out=runs/stop_sweep$([ "$1" = val_seen ] || echo _unseen)/c$2_stop$3
  [ -f "$out/kidnap.json" ] || stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt \
    --split "$1" --seeds 0 1 2 --agents stratxplore --scenarios close --quiet --out "$out" \
    --confidence-threshold "$2" --stop-threshold "$3" --opening-prior 0 \
    --relocated-threshold none --relocated-stop-threshold none --relocated-return-steps 0
}
for t in $THRESHOLDS; do for s in $STOPS; do close_run val_seen "$t" "$s"; done; done
for row in $UNSEEN; do close_run val_unseen "${row%:*}" "${row#*:}"; done
python - <<'PY'
import json
import os
from pathlib import Path

from stratxplore.data.io import atomic_write, write_json_atomic
from stratxplore.experiments.kidnap import close_sweep_table


def table(split, study, sweep, runs):
    rows = [("neural (no switch)", study["results"]["neural"]),
            ("stratxplore, c_thresh 0.0, no stop (chosen)", study["results"]["stratxplore"])]
    rows += [(f"stratxplore, c_thresh {t}, stop at P(stop) >= {s}",
              json.loads(Path(f"runs/{sweep}/c{t}_stop{s}/kidnap.json").read_text())["results"]["stratxplore"])
             for t, s in runs]
    planner = rows[0][1]["scenarios"]["close"]["d_sr"]["mean"]
    table, rows_json = close_sweep_table(rows)
    return [f"Close kidnaps on {split} (seeds 0, 1, 2; {study['episodes']:,} episodes). The issue's target, a loss "
            f"at most two thirds of the planner's, is {2 * planner / 3:+.2f} SR here.", "", *table], rows_json

grid = [(t, s) for t in os.environ["THRESHOLDS"].split() for s in os.environ["STOPS"].split()]
seen, seen_json = table("val_seen", json.loads(Path("results/kidnap_val_seen.json").read_text()), "stop_sweep", grid)
without_prior = json.loads(Path("results/kidnap_without_opening_prior.json").read_text())
unseen, unseen_json = table("val_unseen", without_prior, "stop_sweep_unseen",
                            [tuple(row.split(":")) for row in os.environ["UNSEEN"].split()])
lines = ["Where the switch fires, stop when the planner's stop probability is at least P, else explore (not the "
         "paper's; `--stop-threshold`), against Close kidnaps. The loss is against each agent's own SR without a "
         "kidnap; the last column is the SR with the kidnap.", "", *seen, "", *unseen]
atomic_write(Path("results/kidnap_stop_sweep.md"), lambda f: f.write("\n".join(lines) + "\n"))
write_json_atomic(Path("results/kidnap_stop_sweep.json"), {"val_seen": seen_json, "val_unseen": unseen_json},
                  indent=2)
print("\n".join(lines))
PY
