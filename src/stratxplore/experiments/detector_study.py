"""The progress detector: what the anchors did for "when to recover" (the self-monitoring agent's progress monitor,
the regretful agent's progress value), on the learned switch's features.

A model of being lost (``targets.is_lost``: no move from here is on course, which is where the ground-truth switch of
``study ablations`` fires) is regressed on the planner's own rollouts of train episodes, a share of them given one
random move so that their states look like unseen houses'. It is judged as a detector of being lost beside the
planner's own confidence (as the paper's test reads it) and a learned switch in use, and run as the switch
(``switch="learned"``: it fires where the predicted chance of being lost is above a threshold; everything else as
the switch in use) on the selection split, against the switch in use; the threshold chosen there is run on
val_unseen. Where it beats the switch in use on the whole selection split it is saved beside the checkpoint as the
learned switch in use (``save_detector``), at the threshold, cap and stop rule chosen and the in-use switch's other
settings.
"""

import os
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..agents.policy import Policy
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..features.provider import ObjectObservations
from ..recovery import RecoveryConfig
from ..recovery.learned_switch import LearnedSwitch
from ..recovery.switch_features import FEATURES
from .confidence_study import roc_auc
from .forks import ForkConfig, step_records
from .recovery_study import calibrate_switch, wrapped_run
from .switch_fit import detector, fit_trees
from .switch_study import cell, keep_learned_switch, paper_switch_fires, where_it_fires
from .tables import stop_cell

# Larger trees than the learned switch's: being lost is a strong signal in these features, where exploring's gain
# is a weak one that larger trees overfit.
TREES = {"max_iter": 300, "learning_rate": 0.05, "max_leaf_nodes": 15, "min_samples_leaf": 100,
         "l2_regularization": 1.0}


def fit_detector(steps: Mapping[str, np.ndarray], seed: int = 0) -> LearnedSwitch:
    """The chance of being lost given the switch's features, from ``step_records``' rows."""
    if not len(steps["lost"]):
        raise ValueError("no step recorded: nothing to fit the progress detector on")
    return fit_trees(steps["features"], steps["lost"].astype(float), seed, TREES)


def judge(model: LearnedSwitch, threshold: float, in_use: RecoveryConfig, steps: Mapping[str, np.ndarray],
          in_use_model: LearnedSwitch | None = None) -> dict:
    """The detectors of being lost on ``steps``: the planner's confidence (its largest S_conf over the candidates
    the paper's test at ``in_use``'s c_thresh reads, firing where that test does), the switch in use where it is a
    learned one (``in_use_model`` above its gain threshold), and the progress detector above ``threshold``; with
    each one's ROC AUC for being off course (``study confidence``'s label) beside."""
    x, lost, ids, at = steps["features"], steps["lost"], steps["instr_id"], steps["step"]
    tested = "max S_conf unvisited" if in_use.switch_candidates == "unvisited" else "max S_conf"
    scores = {"confidence": 1 - x[:, FEATURES.index(tested)], "progress": model.gain(x)}
    out = {"steps": int(len(lost)), "lost_share": float(lost.mean()) if len(lost) else None,
           "confidence": detector(scores["confidence"], lost, None, ids, at, fires=paper_switch_fires(x, in_use)),
           "progress": detector(scores["progress"], lost, threshold, ids, at)}
    if in_use_model is not None:
        scores["in_use"] = in_use_model.gain(x)
        out["in_use"] = detector(scores["in_use"], lost, in_use.gain_threshold, ids, at)
    for name, score in scores.items():
        auc = roc_auc(score, steps["off_course"])
        out[name]["off_course_auc"] = None if np.isnan(auc) else auc
    return out


def run_detector_study(policy: Policy, observations: ObjectObservations, in_use: RecoveryConfig,
                       train: Sequence[Episode], selection: Sequence[Episode], unseen: Sequence[Episode],
                       graphs: Mapping[str, NavGraph], thresholds: Sequence[float], max_steps: int = 15,
                       perturb: float = 0.5, spl_tolerance: float | None = 1.0, seed: int = 0,
                       progress: bool = True, in_use_model: LearnedSwitch | None = None,
                       caps: Sequence[int | None] | None = None, stops: Sequence[float] = ()) -> dict:
    """The study (see the module's docstring); ``in_use``: the switch the checkpoint runs with (``in_use_model``:
    its model, where it is a learned one); ``caps``: the exploration caps crossed with ``thresholds`` (default: the
    switch in use's); ``stops``: stop probabilities of the stop rule crossed with them beside the in-use switch's
    rule. The result holds the fitted detector under "model" (for ``save_detector``; not a table's
    field)."""
    rollouts = step_records(policy, observations, train, graphs, ForkConfig(perturb=perturb, seed=seed,
                                                                             max_steps=max_steps), progress)
    model = fit_detector(rollouts, seed)
    caps = (in_use.max_explorations,) if caps is None else caps
    rules = (in_use.stop_threshold, *(p for p in stops if p != in_use.stop_threshold))
    labels = [{"gain_threshold": t, "max_explorations": c, "stop_threshold": p}
              for t in sorted(thresholds) for c in caps for p in rules]
    rows = [(label, chosen_switch(in_use, label)) for label in labels]
    grid = calibrate_switch(policy, observations, rows, selection, graphs, max_steps, progress, spl_tolerance,
                            ties="the lower threshold, then the earlier cap, then the stop rule in use", learned=model)
    chosen = grid["grid"][grid["chosen"]]
    switch = chosen_switch(in_use, chosen)
    in_use_run = wrapped_run(policy, observations, in_use, selection, graphs, max_steps, progress, in_use_model)
    never = replace(in_use, switch="threshold", confidence_threshold=0.0, switch_candidates="all")
    unseen_runs = {"alone": wrapped_run(policy, observations, never, unseen, graphs, max_steps, progress),
                   "in use": wrapped_run(policy, observations, in_use, unseen, graphs, max_steps, progress,
                                         in_use_model),
                   "detector": wrapped_run(policy, observations, switch, unseen, graphs, max_steps, progress,
                                           model)}
    greedy = ForkConfig(perturb=0.0, max_steps=max_steps)
    judged = {name: judge(model, chosen["gain_threshold"], in_use,
                          step_records(policy, observations, eps, graphs, greedy, progress), in_use_model)
              for name, eps in (("selection", selection), ("val_unseen", unseen))}
    wins = (round(chosen["sr"], 2), round(chosen["spl"], 2)) > (round(in_use_run["sr"], 2),
                                                                 round(in_use_run["spl"], 2))
    return {"fit_on": {"episodes": len(train), "steps": int(len(rollouts["lost"])), "perturb": perturb,
                       "lost_share": float(rollouts["lost"].mean())},
            "in_use": {"switch": in_use.switch, "confidence_threshold": in_use.confidence_threshold,
                       "switch_candidates": in_use.switch_candidates, "gain_threshold": in_use.gain_threshold,
                       "max_explorations": in_use.max_explorations, "stop_threshold": in_use.stop_threshold},
            "grid": grid, "in_use_run": in_use_run, "beats_in_use": bool(wins and not grid["off"]),
            "val_unseen": unseen_runs, "detector": judged, "model": model}


def chosen_switch(in_use: RecoveryConfig, row: Mapping) -> RecoveryConfig:
    """The progress detector's switch at a row of the study's grid: everything else as the switch in use."""
    return replace(in_use, switch="learned", gain_threshold=row["gain_threshold"],
                   max_explorations=row["max_explorations"], stop_threshold=row["stop_threshold"])


def save_detector(checkpoint: str | os.PathLike, model: LearnedSwitch, result: Mapping, in_use: RecoveryConfig,
                  chosen_on: str) -> Path:
    """Save the progress detector beside ``checkpoint`` as its learned switch in use: firing above the threshold
    chosen in ``result`` (``run_detector_study``'s), at most as often as the cap chosen, with the stop rule chosen,
    everything else as ``in_use``. The file it wrote."""
    switch = chosen_switch(in_use, result["grid"]["grid"][result["grid"]["chosen"]])
    fit = result["fit_on"]
    return keep_learned_switch(checkpoint, model, switch, True, chosen_on, f"{result['grid']['by']}; against the "
                               "switch in use, by SR, then SPL",
                               f"a progress detector (the chance of being lost) fit on {fit['steps']} steps of "
                               f"{fit['episodes']} train episodes' own rollouts")


def detector_study_markdown(result: Mapping, selection: str) -> str:
    fit, use = result["fit_on"], result["in_use"]
    grid, chosen = result["grid"], result["grid"]["grid"][result["grid"]["chosen"]]
    test = f"c_thresh {use['confidence_threshold']:g} over {use['switch_candidates']} candidates"
    stop = f"stop {stop_cell(use['stop_threshold'])}"
    if use["switch"] == "learned":
        paper = f"the switch in use (learned, gain above {use['gain_threshold']:g}, {_cap(use['max_explorations'])}, " \
                f"{stop})"
    else:
        paper = f"the switch in use ({test}, {stop})"
    lines = [f"Fit on {fit['steps']} steps of {fit['episodes']} train episodes' own rollouts "
             f"({100 * fit['perturb']:g}% of them given one random move; {100 * fit['lost_share']:.1f}% of the steps "
             f"lost). Threshold, cap and stop rule chosen on {selection} by {grid['by']}: {_detector(chosen)}"
             + (" (off: the planner alone is better)" if grid["off"] else "") + ".", "",
             "### As a detector of being lost (no move from here on course)", "",
             "| split | detector | ROC AUC | fires (steps) | precision | recall | steps late | ROC AUC for off "
             "course |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for split, judged in result["detector"].items():
        name = selection if split == "selection" else split
        for label, key in ((f"the planner's confidence, as the paper's test at {test} reads it", "confidence"),
                           (paper, "in_use"),
                           (f"the progress detector above {chosen['gain_threshold']:g}", "progress")):
            if key not in judged:
                continue
            m = judged[key]
            lines.append(f"| {name} | {label} | {cell(m['auc'], 4)} | {where_it_fires(m)} | "
                         f"{cell(m.get('off_course_auc'), 4)} |")
    lines += ["", "### As the switch", "", "| split | switch | SR | SPL | TL | fired (episodes) |",
              "|---|---|---:|---:|---:|---:|"]
    lines.append(_run_row(selection, "the planner alone", grid["alone"]))
    lines.append(_run_row(selection, paper, result["in_use_run"]))
    for i, row in enumerate(grid["grid"]):
        mark = " (chosen)" if i == grid["chosen"] else ""
        lines.append(_run_row(selection, f"the progress detector {_detector(row)}{mark}", row))
    for key, label in (("alone", "the planner alone"), ("in use", paper),
                       ("detector", f"the progress detector {_detector(chosen)}")):
        lines.append(_run_row("val_unseen", label, result["val_unseen"][key]))
    lines += ["", f"The progress detector's switch {'beats' if result['beats_in_use'] else 'does not beat'} the "
                  f"switch in use on {selection}" + ("; it is saved beside the checkpoint as the switch in use."
                                                    if result.get("saved") else ".")]
    return "\n".join(lines)


def _run_row(split: str, name: str, r: Mapping) -> str:
    return f"| {split} | {name} | {r['sr']:.2f} | {r['spl']:.2f} | {r['tl']:.2f} | {r['fired_pct']:.1f}% |"


def _cap(cap: int | None) -> str:
    return "no cap" if cap is None else f"at most {cap} exploration" + ("s" if cap > 1 else "")


def _detector(row: Mapping) -> str:
    return f"above {row['gain_threshold']:g}, {_cap(row['max_explorations'])}, stop {stop_cell(row['stop_threshold'])}"
