#!/bin/bash
# Can the switch's threshold buy robustness to Close kidnaps? stratxplore on val_seen (where a choice may be made),
# Close only, seeds 0-2, c_thresh 0.1 to 0.7 over unvisited candidates (the rest of the switch as chosen), beside
# the planner alone and the chosen switch (c_thresh 0.0) of results/kidnap_val_seen.json.
# -> results/kidnap_close_sweep.{md,json} (1.3 min per threshold on 2 AVX2 cores)
set -e
for t in 0.1 0.2 0.3 0.4 0.5 0.6 0.7; do
  [ -f runs/close_sweep/c$t/kidnap.json ] && continue
  stratxplore study kidnap --checkpoint results/checkpoints/default.weights.pt --split val_seen --seeds 0 1 2 \
    --agents stratxplore --scenarios close --confidence-threshold $t --quiet --out runs/close_sweep/c$t
done
python - <<'PY'
import json
from pathlib import Path

base = json.loads(Path("results/kidnap_val_seen.json").read_text())["results"]
rows = [("neural (no switch)", base["neural"]), ("stratxplore, c_thresh 0.0 (chosen)", base["stratxplore"])]
for t in ("0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7"):
    rows.append((f"stratxplore, c_thresh {t}",
                 json.loads(Path(f"runs/close_sweep/c{t}/kidnap.json").read_text())["results"]["stratxplore"]))
planner = base["neural"]["scenarios"]["close"]["d_sr"]["mean"]
lines = ["Close kidnaps on val_seen (seeds 0, 1, 2; 735 of 1,021 episodes kidnapped per run) against the switch's "
         f"threshold. The issue's target, a loss at most two thirds of the planner's, is {2 * planner / 3:+.2f} SR.",
         "", "| agent | SR | SPL | Close: dSR (min..max) | dSPL | loss / planner's |", "|---|---:|---:|---:|---:|---:|"]
table = {}
for name, r in rows:
    c = r["scenarios"]["close"]
    d = c["d_sr"]
    lines.append(f"| {name} | {r['baseline']['sr']:.2f} | {r['baseline']['spl']:.2f} | {d['mean']:+.2f} "
                 f"({d['min']:+.1f}..{d['max']:+.1f}) | {c['d_spl']['mean']:+.2f} | {d['mean'] / planner:.0%} |")
    table[name] = {"baseline": r["baseline"], "close": c}
Path("results/kidnap_close_sweep.md").write_text("\n".join(lines) + "\n")
Path("results/kidnap_close_sweep.json").write_text(json.dumps(table, indent=2) + "\n")
print("\n".join(lines))
PY
