# Sourced by results/first_step.sh, local_depth.sh, first_step_levers.sh and the fine-tunes after them: fine-tunes of
# the committed planner, each judged by its first decisions.
#   first_step_run RUNS NAME [CONFIG KEY=VALUE...]
# trains RUNS/NAME from the committed weights with CONFIG and the overrides (unless RUNS/NAME/best.weights.pt is
# there; NAME "committed" stands for the committed checkpoint itself), then runs `study planner --max-steps 1` on
# both splits (every teacher-forced state is a first decision: the train sample's and the split's accuracies are
# first-step accuracies) into RUNS/NAME/first_SPLIT.json (unless there).
# The tables in results/ were run from stage 4's weights, the default checkpoint before stage 5: set FIRST_STEP_BASE
# to them to rerun (results/README.md's stage 4, or: git show ae259e1:results/checkpoints/default.weights.pt > F).
# Every run here is judged without the opening prior (`--opening-prior 0`): the fine-tunes have none saved beside
# them, and the committed row must run as they do.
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
      --train-episodes 2000 --opening-prior 0 --quiet --json "$dir/first_$split.json" > /dev/null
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
        --checkpoint "$ckpt" --opening-prior 0 --quiet --json "$runs/$name/neural_$split.json" > /dev/null
    done
  done
}

# option_vs_control RUNS OUT FIELD LABEL NAME VALUE [CONTROL_VALUE]: the committed row and RUNS/NAME, a fine-tune of
# the committed checkpoint at stage 7's recipe (mirror2.sh's: DUET's two rollouts, one epoch at batch 64, lr 1e-4,
# half the episodes reflected, seed 1) with FIELD=VALUE, and with CONTROL=1 its control RUNS/plain
# (FIELD=CONTROL_VALUE, 0 unless given), judged at the first step and by the neural agent on the whole splits ->
# OUT.{md,json} (FIELD's column headed LABEL).
option_vs_control() {
  local runs=$1 out=$2 field=$3 label=$4 name=$5 value=$6 control=${7:-0} names="committed $5"
  local recipe=(recipe=duet epochs=1 lr=0.0001 warmup_steps=25 val_episodes=300 val_full_at_end=false
                model.text_adapter_layers=1 mirror_prob=0.5 seed=1)
  first_step_run "$runs" committed
  first_step_run "$runs" "$name" configs/default.yaml "${recipe[@]}" "$field=$value"
  if [ "${CONTROL:-0}" = 1 ]; then
    first_step_run "$runs" plain configs/default.yaml "${recipe[@]}" "$field=$control"
    names="committed plain $name"
  fi
  # shellcheck disable=SC2086
  whole_splits "$runs" $names
  # shellcheck disable=SC2086
  python "$(dirname "$0")/first_step_table.py" "$runs" "$out" "$field:$label" $names
}
