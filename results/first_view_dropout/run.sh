#!/usr/bin/env bash
# First-view dropout (`first_view_dropout`, train/first_view_dropout.py): at the first decision the planner is right
# in 0.585 of val_unseen's episodes, and a compass that reads only the opening's turn is right more often wherever
# the opening names one (turn around 0.723 against 0.582; results/studies/planner_val_unseen.md), while on val_seen
# the planner is level with it or ahead: in new houses the views mislead the first decision. With probability p an
# episode's first teacher-forced decision is seen without its views, so that it must be made from the words and
# the candidates' headings. A fine-tune of the committed planner at stage 7's recipe (DUET's two rollouts, one epoch
# at batch 64, lr 1e-4, half the episodes reflected, seed 1): mirror2.sh's run with p = 0.5. Its twin with p = 0
# is mirror2.sh's row (float32 on AVX2 cores); CONTROL=1 trains it again on this machine. Judged as mirror.sh's
# runs (results/first_step_runs.sh) and by the neural agent on the whole splits.
# usage: [CONTROL=1] bash results/first_view_dropout.sh [RUNS_DIR]   (writes results/first_view_dropout.{md,json};
# per run 25 to 50 min of training on 2 cores with bfloat16 and 6 to 11 of studies, 8 more for the committed row)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
option_vs_control "${1:-runs/first_view_dropout}" results/first_view_dropout first_view_dropout \
  "first-view dropout" blind0.5 0.5
