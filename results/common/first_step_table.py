"""The table of results/first_step_runs.sh's runs: first-step accuracies and SR / SPL on the 300-episode subsets.
usage: python results/first_step_table.py RUNS OUT FIELD:LABEL[,FIELD:LABEL...] NAME...
writes OUT.md and OUT.json; each FIELD is a model or training option the runs differ in (its column is headed
LABEL; a model option may be written with --set's "model." prefix). Where every run's study has the first step
with the views hidden (`study planner` since first-view dropout), it and the mean of both passes are two more
columns per split; where every run has the neural agent's metrics on the whole splits (RUNS/NAME/neural_SPLIT.json,
from `compare --json`), their SR / SPL are two more."""

import json
import os
import sys
from pathlib import Path

import yaml

from stratxplore.train.checkpoint import load_checkpoint
from stratxplore.train.config import from_dict

BASE = os.environ.get("FIRST_STEP_BASE", "results/checkpoints/default.weights.pt")  # as in first_step_runs.sh

runs, out, names = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[4:]
columns = dict(pair.split(":") for pair in sys.argv[3].split(","))
splits = ("val_seen", "val_unseen")
whole = all((runs / name / f"neural_{s}.json").is_file() for name in names for s in splits)
blind = all("first_step_averaged" in json.loads((runs / name / f"first_{s}.json").read_text())
            for name in names for s in splits)


def option(train, field: str):
    """A model option (with or without --set's "model." prefix) or a training one of a run's configuration."""
    name = field.removeprefix("model.")
    return getattr(train.model, name) if hasattr(train.model, name) else getattr(train, name)


rows = {}
lines = [f"| run | {' | '.join(columns.values())} | train first step | val_seen first step | val_unseen first step "
         + ("| val_seen views hidden / averaged | val_unseen views hidden / averaged " if blind else "")
         + "| val_seen SR / SPL (300) | val_unseen SR / SPL (300) |"
         + (" val_seen SR / SPL | val_unseen SR / SPL |" if whole else ""),
         "|---|" + "---:|" * (len(columns) + 5 + 2 * blind + 2 * whole)]
for name in names:
    seen, unseen = (json.loads((runs / name / f"first_{s}.json").read_text()) for s in ("val_seen", "val_unseen"))
    # A run's config.yaml; an averaged run (soups.sh) has only its weights file; the committed row neither, so
    # the base checkpoint's own configuration.
    config, weights = runs / name / "config.yaml", runs / name / "best.weights.pt"
    train = (from_dict(yaml.safe_load(config.read_text()), str(config), saved=True) if config.is_file()
             else load_checkpoint(weights if weights.is_file() else BASE)["config"])
    values = {field: option(train, field) for field in columns}
    history = runs / name / "val_history.json"
    last = json.loads(history.read_text())[-1] if history.is_file() else {}
    rows[name] = {**values,
                  "train_first_step": seen["teacher_forced_accuracy"]["train"]["accuracy"],
                  "val_seen_first_step": seen["first_step"]["accuracy"],
                  "val_unseen_first_step": unseen["first_step"]["accuracy"],
                  **({f"{s}_first_step_{k}": study[f"first_step_{k}"] for s, study in (("val_seen", seen),
                     ("val_unseen", unseen)) for k in ("without_views", "averaged")} if blind else {}),
                  **{f"{s}_{m}_300": round(last[f"{s}_{m}"], 2) if last else None
                     for s in splits for m in ("sr", "spl")}}
    if whole:
        for s in splits:
            metrics = json.loads((runs / name / f"neural_{s}.json").read_text())["neural"]
            rows[name].update({f"{s}_sr": round(metrics["sr"], 2), f"{s}_spl": round(metrics["spl"], 2)})
    r = rows[name]
    pair = lambda s: "" if r[f"{s}_sr_300"] is None else f"{r[f'{s}_sr_300']} / {r[f'{s}_spl_300']}"  # noqa: E731
    lines.append(f"| {name} | {' | '.join(map(str, values.values()))} | {r['train_first_step']} | "
                 f"{r['val_seen_first_step']} | {r['val_unseen_first_step']} | "
                 + "".join(f"{r[f'{s}_first_step_without_views']} / {r[f'{s}_first_step_averaged']} | "
                           for s in splits if blind)
                 + f"{pair('val_seen')} | {pair('val_unseen')} |"
                 + "".join(f" {r[f'{s}_sr']} / {r[f'{s}_spl']} |" for s in splits if whole))
out.with_suffix(".json").write_text(json.dumps(rows, indent=2) + "\n")
out.with_suffix(".md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
