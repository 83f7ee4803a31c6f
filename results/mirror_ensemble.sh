#!/usr/bin/env bash
# The mirror ensemble (`--mirror-ensemble`, agents/mirror.py): the committed planner scores each step as it is and
# reflected left to right ("left" and "right" swapped in the instruction) and averages the two, a test-time
# augmentation at the cost of a second pass. Against the same checkpoint with one pass (results/default/ and
# results/studies/planner_val_unseen.json, from `bash results/evaluate_default.sh` and `study planner`): neural and
# stratxplore (the switch saved beside the checkpoint, calibrated with one pass) on both whole splits, and the
# planner study on val_unseen. Judged on val_seen.
# usage: bash results/mirror_ensemble.sh [OUT_DIR]   (writes results/mirror_ensemble.{md,json}; 20 min on 2 AVX2 cores)
set -euo pipefail
out=${1:-runs/mirror_ensemble}
ckpt=results/checkpoints/default.weights.pt
mkdir -p "$out"
if [ ! -f "$out/seconds" ]; then
  start=$(date +%s)
  bash "$(dirname "$0")/evaluate_default.sh" "$ckpt" "$out" --mirror-ensemble
  echo "$(( $(date +%s) - start ))" > "$out/seconds"
fi
[ -f "$out/planner_val_unseen.json" ] || stratxplore study planner --checkpoint "$ckpt" --split val_unseen --mirror-ensemble --quiet \
  --json "$out/planner_val_unseen.json" > /dev/null
python - "$out" <<'PY'
import json, sys
from pathlib import Path
from stratxplore.data.io import atomic_write, write_json_atomic
out = Path(sys.argv[1])
runs = {"one pass": (Path("results/default"), Path("results/studies/planner_val_unseen.json")),
        "mirror ensemble": (out, out / "planner_val_unseen.json")}
rows = {}
for name, (metrics, planner) in runs.items():
    row = {f"{a}_{s}": {k: round(v, 2) for k, v in json.loads((metrics / f"{a}_{s}_metrics.json").read_text()).items()
                        if k in ("sr", "spl")} for a in ("neural", "stratxplore") for s in ("val_seen", "val_unseen")}
    study = json.loads(planner.read_text())
    row.update(first_step=study["first_step"]["accuracy"], behind=study["by_direction"]["behind"]["accuracy"],
               swap=study["left_right_swap"]["moved_the_right_way"],
               teacher_forced=study["teacher_forced_accuracy"]["val_unseen"]["accuracy"])
    rows[name] = row
cells = lambda r, k: f"{r[k]['sr']:.2f} / {r[k]['spl']:.2f}"  # noqa: E731
lines = ["| planner | neural val_seen | stratxplore val_seen | neural val_unseen | stratxplore val_unseen "
         "| val_unseen first step | behind | left/right swap | teacher-forced step |", "|---|" + "---:|" * 8]
for name, r in rows.items():
    lines.append(f"| {name} | {cells(r, 'neural_val_seen')} | {cells(r, 'stratxplore_val_seen')} | "
                 f"{cells(r, 'neural_val_unseen')} | {cells(r, 'stratxplore_val_unseen')} | {r['first_step']} | "
                 f"{r['behind']} | {r['swap']} | {r['teacher_forced']} |")
seconds = int((out / "seconds").read_text())
lines += ["", f"SR / SPL on the whole splits (max 15 actions). The ensemble's four runs took {seconds / 60:.1f} min."]
write_json_atomic(Path("results/mirror_ensemble.json"), {"rows": rows, "ensemble_seconds": seconds}, indent=2)
atomic_write(Path("results/mirror_ensemble.md"), lambda f: f.write("\n".join(lines) + "\n"))
print("\n".join(lines))
PY
