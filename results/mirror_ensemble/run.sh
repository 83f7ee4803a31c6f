#!/usr/bin/env bash
# The mirror ensemble (`--mirror-ensemble`, agents/mirror.py): the committed planner scores each step as it is and
# reflected left to right ("left" and "right" swapped in the instruction) and averages the two, a test-time
# augmentation at the cost of a second pass. Both without the opening prior (`--opening-prior 0`: this study came
# before it), against the same checkpoint with one pass (results/without_opening_prior.sh): neural and stratxplore
# (the switch saved beside the checkpoint) on both whole splits, and the planner study on val_unseen. Judged on
# val_seen.
# usage: bash results/mirror_ensemble.sh [OUT_DIR]   (writes results/mirror_ensemble.{md,json}; 20 min on 2 AVX2 cores)
set -euo pipefail
out=${1:-runs/mirror_ensemble}
ckpt=results/checkpoints/default.weights.pt
mkdir -p "$out"
bash "$(dirname "$0")/without_opening_prior.sh"
if [ ! -f "$out/seconds" ]; then
  start=$(date +%s)
  bash "$(dirname "$0")/evaluate_default.sh" "$ckpt" "$out" --mirror-ensemble --opening-prior 0
  echo "$(( $(date +%s) - start ))" > "$out/seconds"
fi
[ -f "$out/planner_val_unseen.json" ] || stratxplore study planner --checkpoint "$ckpt" --split val_unseen \
  --mirror-ensemble --opening-prior 0 --quiet --json "$out/planner_val_unseen.json" > /dev/null
python - "$out" <<'PY'
import sys
from pathlib import Path
sys.path.insert(0, "results")
from option_table import option_lines, option_rows
from stratxplore.data.io import atomic_write, write_json_atomic
out = Path(sys.argv[1])
one_pass = Path("runs/without_opening_prior")
rows = option_rows({"one pass": (one_pass, one_pass / "planner_val_unseen.json"),
                    "mirror ensemble": (out, out / "planner_val_unseen.json")})
lines = option_lines(rows)
seconds = int((out / "seconds").read_text())
lines += ["", f"SR / SPL on the whole splits (max 15 actions). The ensemble's four runs took {seconds / 60:.1f} min."]
write_json_atomic(Path("results/mirror_ensemble.json"), {"rows": rows, "ensemble_seconds": seconds}, indent=2)
atomic_write(Path("results/mirror_ensemble.md"), lambda f: f.write("\n".join(lines) + "\n"))
print("\n".join(lines))
PY
