#!/usr/bin/env bash
# Batch 64 (the learning rate scaled by sqrt(2), half the warm-up updates) against batch 32 at 3e-4, the default
# before it: three teacher-forced epochs from scratch each, the same seed; per epoch the fixed 300-episode subsets,
# after the last the whole of val_seen and val_unseen; wall-clock of the whole run (training and validation).
# usage: bash results/batch_size.sh [RUNS_DIR]   (skips runs RUNS_DIR already holds; writes OUT.md and OUT.json,
#        OUT=${BATCH_SIZE_OUT:-results/batch_size})
set -euo pipefail
runs=${1:-runs/batch}
out=${BATCH_SIZE_OUT:-results/batch_size}
declare -A args=(
  [bs32]="epochs=3 batch_size=32 lr=0.0003 warmup_steps=200"
  [bs64]="epochs=3 batch_size=64 lr=0.00042 warmup_steps=100"
)
mkdir -p "$runs"
for name in bs32 bs64; do
  if [ ! -f "$runs/$name/val_history.json" ]; then
    start=$(date +%s)
    # shellcheck disable=SC2086
    stratxplore train --config configs/default.yaml --out "$runs/$name" --force --quiet --set ${args[$name]}
    echo $(( $(date +%s) - start )) > "$runs/$name.seconds"
  fi
done
python - "$runs" "$out" <<'PY'
import json, sys
from pathlib import Path
runs, out = Path(sys.argv[1]), sys.argv[2]
rows = {}
for name in ("bs32", "bs64"):
    history = json.loads((runs / name / "val_history.json").read_text())
    rows[name] = {"epochs": [{k: round(v, 2) for k, v in e.items()} for e in history],
                  "minutes": round(int((runs / f"{name}.seconds").read_text()) / 60, 1)}
lines = ["| run | epoch 0 val_seen SR (300) | epoch 1 val_seen SR (300) | val_seen SR / SPL | val_unseen SR / SPL | "
         "minutes |", "|---|---:|---:|---:|---:|---:|"]
for name, r in rows.items():
    e, last = r["epochs"], r["epochs"][-1]
    lines.append(f"| {name} | {e[0]['val_seen_sr']} | {e[1]['val_seen_sr']} | {last['val_seen_sr']} / "
                 f"{last['val_seen_spl']} | {last['val_unseen_sr']} / {last['val_unseen_spl']} | {r['minutes']} |")
Path(out + ".md").write_text("\n".join(lines) + "\n")
Path(out + ".json").write_text(json.dumps(rows, indent=2) + "\n")
print("\n".join(lines))
PY
