#!/usr/bin/env bash
# Weight averaging (`stratxplore average`), no training: the mean of the weights of fine-tunes that share a start.
# soup_sighted is the three sighted epochs (sighted.sh, then sighted_epoch.sh 2 and 3: one run of three epochs, each
# from the last), stochastic weight averaging over epochs; soup_annotated is the committed planner and its
# mirrored fine-tune (mirror2.sh). Judged as sighted.sh's runs: first steps and the whole splits, chosen on val_seen.
# usage: bash results/soups.sh [RUNS_DIR]   (writes results/soups.{md,json}; needs the runs of mirror2.sh and the
# sighted scripts in RUNS_DIR; 14 min on 2 AVX2 cores)
set -euo pipefail
runs=${1:-runs/mirror2}
source "$(dirname "$0")/first_step_runs.sh"
average() {  # average NAME RUN_WEIGHTS...
  mkdir -p "$runs/$1"
  [ -f "$runs/$1/best.weights.pt" ] || stratxplore average "${@:2}" --out "$runs/$1/best.weights.pt" > /dev/null
}
average soup_sighted "$runs"/sighted{,2,3}/best.weights.pt
average soup_annotated "$committed" "$runs/mirror2/best.weights.pt"
for name in soup_sighted soup_annotated; do first_step_run "$runs" "$name"; done
whole_splits "$runs" soup_sighted soup_annotated
python "$(dirname "$0")/first_step_table.py" "$runs" results/soups "view_objects:view objects" \
  committed mirror2 soup_annotated sighted sighted2 sighted3 soup_sighted
