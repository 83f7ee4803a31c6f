#!/bin/bash
# Walk back only where the planner is unsure of the landing? After results/kidnap_return_sweep.sh chose how far
# the agent walks back (N moves), --relocated-return-threshold C (not the paper's) lets it walk back only where
# every candidate's S_conf at the landing is below C, and keep a landing it is sure of (a Guiding kidnap sets it
# ahead on the path). stratxplore on val_seen (where a choice may be made), all four scenarios, seeds 0-2, beside
# the planner alone; the C with the largest mean change over the four scenarios is written into
# the recovery section of results/checkpoints/default.settings.json, which every later run reads.
# -> results/kidnap_return_gate.{md,json} (about 3.3 min per run on 2 AVX2 cores, 16.6 for the 5)
set -euo pipefail
export GATES=${GATES:-"0.5 0.7 0.9 1.0"}
CHECKPOINT=results/checkpoints/default.weights.pt
N=$(python -c "from stratxplore.data.io import read_beside as r; print(r('$CHECKPOINT', 'recovery')['relocated_return_steps'])")
run() {  # run DIR FLAGS...
  [ -f "$1/kidnap.json" ] || stratxplore study kidnap --checkpoint $CHECKPOINT --split val_seen --seeds 0 1 2 \
    --quiet --out "$1" "${@:2}"
}
run runs/return_sweep/all_neural --agents neural
for c in $GATES; do
  run "runs/return_sweep/all_c$c" --agents stratxplore --relocated-threshold none --relocated-stop-threshold none \
    --relocated-explores --relocated-return-steps "$N" --relocated-return-threshold "$c"
done
N=$N python - <<'PY'
import json
import os
from pathlib import Path

from stratxplore.agents.recovery_agent import save_recovery_settings, split_settings
from stratxplore.data.io import read_beside, read_provenance
from stratxplore.data.io import atomic_write, write_json_atomic
from stratxplore.experiments.kidnap import SCENARIOS
from stratxplore.recovery import RecoveryConfig


def entry(folder, agent):
    return json.loads(Path(folder, "kidnap.json").read_text())["results"][agent]


def mean_change(r):
    return sum(r["scenarios"][s]["d_sr"]["mean"] for s in SCENARIOS) / len(SCENARIOS)


gates = os.environ["GATES"].split()
rows = [("neural (no switch)", entry("runs/return_sweep/all_neural", "neural"))]
rows += [(f"stratxplore, walk back where every S_conf < {c}", entry(f"runs/return_sweep/all_c{c}", "stratxplore"))
         for c in gates]
best = max(range(len(gates)), key=lambda i: mean_change(rows[1 + i][1]))  # ties: the lower gate
lines = [f"Walking back (at most {os.environ['N']} moves) only where every candidate's S_conf at the landing is below "
         "C (`--relocated-return-threshold C`; not the paper's), on val_seen, seeds 0, 1, 2: the change in SR "
         "against each agent's own SR without a kidnap, mean over the seeds.", "",
         "| agent | SR | " + " | ".join(SCENARIOS) + " | mean |", "|---|---:|" + "---:|" * (len(SCENARIOS) + 1)]
for name, r in rows:
    lines.append(f"| {name} | {r['baseline']['sr']:.2f} | "
                 + " | ".join(f"{r['scenarios'][s]['d_sr']['mean']:+.2f}" for s in SCENARIOS)
                 + f" | {mean_change(r):+.2f} |")
lines += ["", f"Chosen (the largest mean change): {rows[1 + best][0]}, saved beside the checkpoint."]
atomic_write(Path("results/kidnap_return_gate.md"), lambda f: f.write("\n".join(lines) + "\n"))
write_json_atomic(Path("results/kidnap_return_gate.json"), {
    "val_seen": {name: {"baseline": r["baseline"], "scenarios": r["scenarios"]} for name, r in rows},
    "chosen": float(gates[best])}, indent=2)
checkpoint = Path("results/checkpoints/default.weights.pt")
saved = read_provenance(checkpoint, "recovery")
settings = {**read_beside(checkpoint, "recovery"), "relocated_return_threshold": float(gates[best])}
own, relocation = split_settings(settings)
save_recovery_settings(checkpoint, RecoveryConfig(**own), relocation, **{
    **saved, "relocated_chosen_on": "val_seen kidnaps, seeds 0-2 (results/kidnap_return_sweep.sh, then "
                                    "results/kidnap_return_gate.sh)"})
print("\n".join(lines))
PY
