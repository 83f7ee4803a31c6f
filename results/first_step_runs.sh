# Sourced by results/first_step.sh, local_depth.sh and first_step_levers.sh: fine-tunes of the committed planner,
# each judged by its first decisions.
#   first_step_run RUNS NAME [CONFIG KEY=VALUE...]
# trains RUNS/NAME from the committed weights with CONFIG and the overrides (unless RUNS/NAME/best.weights.pt is
# there; NAME "committed" stands for the committed checkpoint itself), then runs `study planner --max-steps 1` on
# both splits (every teacher-forced state is a first decision: the train sample's and the split's accuracies are
# first-step accuracies) into RUNS/NAME/first_SPLIT.json (unless there).
# The tables in results/ were run from stage 4's weights, the default checkpoint before stage 5: set FIRST_STEP_BASE
# to them to rerun (results/README.md's stage 4, or: git show ae259e1:results/checkpoints/default.weights.pt > F).
committed=${FIRST_STEP_BASE:-results/checkpoints/default.weights.pt}

first_step_run() {
  local dir=$1/$2 ckpt=$1/$2/best.weights.pt
  mkdir -p "$1"
  if [ "$2" = committed ]; then
    mkdir -p "$dir"
    ckpt=$committed
  elif [ ! -f "$ckpt" ]; then
    stratxplore train --config "$3" --out "$dir" --force --quiet --init "$committed" --set "${@:4}" > "$dir.log" 2>&1
  fi
  for split in val_seen val_unseen; do
    [ -f "$dir/first_$split.json" ] || stratxplore study planner --checkpoint "$ckpt" --split "$split" --max-steps 1 \
      --train-episodes 2000 --quiet --json "$dir/first_$split.json" > /dev/null
  done
}

# whole_splits RUNS NAME...: the neural agent of each run on the whole of val_seen and val_unseen
# (RUNS/NAME/neural_SPLIT.json, unless there), the last two columns of first_step_table.py.
whole_splits() {
  local runs=$1 name ckpt split
  for name in "${@:2}"; do
    ckpt=$runs/$name/best.weights.pt
    [ "$name" = committed ] && ckpt=$committed
    for split in val_seen val_unseen; do
      [ -f "$runs/$name/neural_$split.json" ] || stratxplore compare --split "$split" --agents neural \
        --checkpoint "$ckpt" --quiet --json "$runs/$name/neural_$split.json" > /dev/null
    done
  done
}
