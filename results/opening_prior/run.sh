#!/usr/bin/env bash
# The opening prior (`--opening-prior BETA`, agents/compass.py; not the paper's): at the first step the committed
# planner's probability of each candidate is multiplied by exp(BETA cos(its heading - the heading the instruction's
# opening names)), where the opening names a move ("turn left", "turn around", "walk straight"...). BETA is chosen
# on val_seen by first-step accuracy (`study planner --max-steps 1`; the first of equals, the smallest) and saved
# beside the checkpoint (the policy section of results/checkpoints/default.settings.json), which makes it the planner's default. The chosen
# one is then run on both whole splits (neural and stratxplore, the switch saved beside the checkpoint) and in the
# whole planner and confidence studies of val_unseen, against the same checkpoint without it (`--opening-prior 0`,
# results/without_opening_prior.sh).
# usage: bash results/opening_prior.sh [OUT_DIR]   (writes results/opening_prior.{md,json} and the checkpoint's
# settings file; 20 min on 2 AVX2 cores, and about 10 more for the runs without the prior)
set -euo pipefail
out=${1:-runs/opening_prior}
ckpt=results/checkpoints/default.weights.pt
betas=(0 0.5 1 1.5 2 3)
mkdir -p "$out"
for beta in "${betas[@]}"; do
  for split in val_seen val_unseen; do
    [ -f "$out/first_${split}_${beta}.json" ] || stratxplore study planner --checkpoint "$ckpt" --split "$split" \
      --max-steps 1 --opening-prior "$beta" --quiet --json "$out/first_${split}_${beta}.json" > /dev/null
  done
done
chosen=$(python - "$out" "${betas[@]}" <<'PY'
import json, sys
out, betas = sys.argv[1], sys.argv[2:]
first = [json.load(open(f"{out}/first_val_seen_{b}.json"))["first_step"]["accuracy"] for b in betas]
print(betas[first.index(max(first))])
PY
)
echo "chosen on val_seen: beta $chosen"
python -c "import sys; from stratxplore.agents.neural import save_policy_settings as save
save(sys.argv[1], float(sys.argv[2]), chosen_on='val_seen', by='first-step accuracy (study planner --max-steps 1), \
the smallest of equals', study='results/opening_prior.md')" "$ckpt" "$chosen"
bash "$(dirname "$0")/without_opening_prior.sh"
if [ ! -f "$out/seconds" ]; then
  start=$(date +%s)
  bash "$(dirname "$0")/evaluate_default.sh" "$ckpt" "$out" --opening-prior "$chosen"
  echo "$(( $(date +%s) - start ))" > "$out/seconds"
fi
[ -f "$out/planner_val_unseen.json" ] || stratxplore study planner --checkpoint "$ckpt" --split val_unseen \
  --opening-prior "$chosen" --quiet --json "$out/planner_val_unseen.json" > /dev/null
[ -f "$out/confidence_val_unseen.json" ] || stratxplore study confidence --checkpoint "$ckpt" --split val_unseen \
  --opening-prior "$chosen" --quiet --json "$out/confidence_val_unseen.json" > /dev/null
python - "$out" "$chosen" "${betas[@]}" <<'PY'
import json, sys
from pathlib import Path
sys.path.insert(0, "results")
from option_table import SPLITS as splits, option_lines, option_rows
from stratxplore.agents.compass import COMPASS
from stratxplore.data.io import atomic_write, write_json_atomic
out, chosen, betas = Path(sys.argv[1]), sys.argv[2], sys.argv[3:]

def named(study):  # first-step accuracy where the opening names a move
    rows = [study["first_step_by_opening"][name] for name in COMPASS]
    states = sum(r["states"] for r in rows)
    return round(sum(r["states"] * r["accuracy"] for r in rows) / states, 4), states


sweep = {}
for beta in betas:
    studies = {s: json.loads((out / f"first_{s}_{beta}.json").read_text()) for s in splits}
    sweep[beta] = {s: {"first_step": studies[s]["first_step"]["accuracy"], "named": named(studies[s])[0]}
                   for s in splits}
counts = {s: named(json.loads((out / f"first_{s}_0.json").read_text()))[1] for s in splits}
lines = ["First-step accuracy with the opening prior, by BETA (`study planner --max-steps 1 --opening-prior BETA`), "
         "over every first step and over those whose opening names a move "
         f"({counts['val_seen']} of val_seen's, {counts['val_unseen']} of val_unseen's). "
         f"BETA is chosen on val_seen: {chosen}.", "",
         "| BETA | val_seen first step | val_seen, opening names a move | val_unseen first step "
         "| val_unseen, opening names a move |", "|---:|---:|---:|---:|---:|"]
for beta, r in sweep.items():
    mark = " (chosen)" if beta == chosen else ""
    lines.append(f"| {beta}{mark} | {r['val_seen']['first_step']} | {r['val_seen']['named']} | "
                 f"{r['val_unseen']['first_step']} | {r['val_unseen']['named']} |")
without = Path("runs/without_opening_prior")
rows = option_rows({"without": (without, without / "planner_val_unseen.json"),
                    f"BETA {chosen}": (out, out / "planner_val_unseen.json")})
lines += ["", *option_lines(rows)]
seconds = int((out / "seconds").read_text())
auc = {name: json.loads(path.read_text())["auc_on_course"] for name, path in
       (("without", without / "confidence_val_unseen.json"),
        ("with", out / "confidence_val_unseen.json"))}
lines += ["", f"SR / SPL on the whole splits (max 15 actions); the planner study on the whole of val_unseen. The four "
          f"runs with the prior took {seconds / 60:.1f} min. The recovery confidence's ROC AUC as a detector of "
          f"being on course (`study confidence --split val_unseen`): {auc['with']} with the prior, {auc['without']} "
          "without."]
write_json_atomic(Path("results/opening_prior.json"), {"chosen": float(chosen), "sweep": sweep, "rows": rows,
                                                       "auc_on_course": auc, "seconds": seconds}, indent=2)
atomic_write(Path("results/opening_prior.md"), lambda f: f.write("\n".join(lines) + "\n"))
print("\n".join(lines))
PY
