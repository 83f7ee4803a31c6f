# Sourced by ablation.sh and pretraining.sh: one run at the shared budget, then its confidence study.
# usage: budget_run RUN_DIR [train arguments ...]   (skips what RUN_DIR already holds; RUN_DIR/seconds: wall-clock)
budget_run() {
  local dir=$1
  shift
  if [ ! -f "$dir/val_history.json" ]; then
    local start
    start=$(date +%s)
    stratxplore train --config configs/default.yaml --out "$dir" --force --quiet "$@"
    echo $(( $(date +%s) - start )) > "$dir/seconds"
  fi
  if [ ! -f "$dir/confidence.json" ]; then
    stratxplore study confidence --checkpoint "$dir/last.pt" --split val_unseen --episodes 300 --quiet \
      --json "$dir/confidence.json" > /dev/null
  fi
}
