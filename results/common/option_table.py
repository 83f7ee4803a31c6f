"""The table of an inference option of the committed planner against the planner without it (results/*.sh that
study one: mirror_ensemble.sh, opening_prior.sh): neural and stratxplore SR / SPL on both whole splits (each run's
RUN/{agent}_{split}_metrics.json, from evaluate_default.sh) and the planner study of val_unseen."""

import json
from pathlib import Path

SPLITS = ("val_seen", "val_unseen")


def option_rows(runs: dict[str, tuple[Path, Path]]) -> dict:
    """{name: (metrics folder, planner study JSON)} -> {name: that run's figures}."""
    rows = {}
    for name, (metrics, planner) in runs.items():
        row = {}
        for a in ("neural", "stratxplore"):
            for s in SPLITS:
                figures = json.loads((metrics / f"{a}_{s}_metrics.json").read_text())
                row[f"{a}_{s}"] = {k: round(figures[k], 2) for k in ("sr", "spl")}
        study = json.loads(planner.read_text())
        row.update(first_step=study["first_step"]["accuracy"], behind=study["by_direction"]["behind"]["accuracy"],
                   swap=study["left_right_swap"]["moved_the_right_way"],
                   teacher_forced=study["teacher_forced_accuracy"]["val_unseen"]["accuracy"])
        rows[name] = row
    return rows


def option_lines(rows: dict) -> list[str]:
    """The Markdown table of ``option_rows``."""
    def cells(r, k):
        return f"{r[k]['sr']:.2f} / {r[k]['spl']:.2f}"

    lines = ["| planner | neural val_seen | stratxplore val_seen | neural val_unseen | stratxplore val_unseen "
             "| val_unseen first step | behind | left/right swap | teacher-forced step |", "|---|" + "---:|" * 8]
    for name, r in rows.items():
        lines.append(f"| {name} | {cells(r, 'neural_val_seen')} | {cells(r, 'stratxplore_val_seen')} | "
                     f"{cells(r, 'neural_val_unseen')} | {cells(r, 'stratxplore_val_unseen')} | {r['first_step']} | "
                     f"{r['behind']} | {r['swap']} | {r['teacher_forced']} |")
    return lines
