#!/usr/bin/env bash
# A second text layer (`model.text_adapter_layers=2`): the first decision is where the planner reads the instruction
# least (results/README.md: where the opening names a turn it is right less often than a compass that reads only
# that turn), and the one trainable layer over the frozen MiniLM's tokens was the lever that moved the first step
# most (first_step_levers.md: +0.007 on val_unseen). The second layer starts as the identity (model/layers.py's
# TextLayer), so the fine-tune starts from the committed planner. A fine-tune at stage 7's recipe (mirror2.sh's:
# DUET's two rollouts, one epoch at batch 64, lr 1e-4, half the episodes reflected, seed 1) against its control with
# one layer, which is the same run as first_view_dropout.sh's control: with CONTROL=1 it is trained here unless
# RUNS_DIR/plain holds it (copy runs/first_view_dropout/plain there to reuse it). Judged as mirror.sh's runs
# (results/first_step_runs.sh) and by the neural agent on the whole splits.
# usage: [CONTROL=1] bash results/text_adapter2.sh [RUNS_DIR]   (writes results/text_adapter2.{md,json}; per run
# 25 to 50 min of training on 2 cores with bfloat16 and 6 to 11 of studies, 8 more for the committed row)
set -euo pipefail
source "$(dirname "$0")/first_step_runs.sh"
option_vs_control "${1:-runs/text_adapter2}" results/text_adapter2 model.text_adapter_layers \
  "text adapter layers" adapter2 2 1
