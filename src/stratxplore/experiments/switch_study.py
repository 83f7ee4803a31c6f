"""The learned switch of a planner, end to end: forks of train episodes, the kinds of model compared by a
cross-validation over houses, the kind and the gain threshold chosen on the selection split by full runs (as the
paper's threshold is calibrated), and the detector judged on the selection split and reported on val_unseen."""

import os
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..agents.policy import Policy
from ..agents.recovery_agent import (
    load_recovery_settings,
    relocation_provenance,
    save_recovery_settings,
    split_settings,
)
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..features.provider import ObjectObservations
from ..recovery import RecoveryConfig
from ..recovery.learned_switch import OPERATING_FIELDS, LearnedSwitch, save_learned_switch
from ..recovery.switch_features import FEATURES
from .confidence_study import roc_auc
from .forks import ForkConfig, Forks, step_records
from .recovery_study import calibrate_switch, wrapped_run
from .switch_fit import (
    cross_validate,
    detector,
    feature_table,
    fit,
    fork_frontier_decisions,
    frontier_pick_rates,
)
from .tables import stop_cell


def choose_switch(policy: Policy, observations: ObjectObservations, forks: Forks, scans: np.ndarray,
                  selection: Sequence[Episode], graphs: Mapping[str, NavGraph], kinds: Sequence[str],
                  thresholds: Sequence[float], caps: Sequence[int | None], max_steps: int = 15,
                  spl_tolerance: float | None = 1.0, seed: int = 0, progress: bool = True,
                  stops: Sequence[float] = ()) -> dict:
    """Each kind fit on every fork, run on ``selection`` at each (gain threshold, exploration cap) and, with
    ``stops``, each crossed with the stop rule off and at each of these stop probabilities (``stop_threshold``, as
    ``calibrate_threshold`` crosses the paper's switch with it); the best run by ``calibrate_switch``'s rule (SR,
    then SPL, within ``spl_tolerance`` of the planner alone's SPL; ties: the lower threshold, then the rule off,
    then the lower probability)."""
    base = RecoveryConfig(switch="learned")
    models = {kind: fit(kind, forks, seed) for kind in kinds}
    rules = [None, *sorted(stops)]
    ties = "the lower threshold" + (", then the stop rule off, then the lower stop probability" if stops else "")
    results = {}
    for kind, model in models.items():
        labels = [{"kind": kind, "gain_threshold": g, "max_explorations": cap, "stop_threshold": p}
                  for cap in caps for g in sorted(thresholds) for p in rules]
        rows = [(label, replace(base, **{k: v for k, v in label.items() if k != "kind"})) for label in labels]
        results[kind] = calibrate_switch(policy, observations, rows, selection, graphs, max_steps, progress,
                                         spl_tolerance, ties=ties, learned=model)
    best = max(kinds, key=lambda k: _rank(results[k]))
    chosen = results[best]["grid"][results[best]["chosen"]]
    config = replace(base, gain_threshold=chosen["gain_threshold"], max_explorations=chosen["max_explorations"],
                     stop_threshold=chosen["stop_threshold"])
    return {"cross_validation": cross_validate(forks, scans, kinds, seed=seed), "features": feature_table(forks),
            "grids": results, "kind": best, "off": results[best]["off"], "model": models[best],
            "config": config, "chosen": chosen, "alone": results[best]["alone"]}


def choose_frontier(policy: Policy, observations: ObjectObservations, forks: Forks, scans: np.ndarray,
                    switch: dict, selection: Sequence[Episode], graphs: Mapping[str, NavGraph],
                    max_steps: int = 15, spl_tolerance: float | None = 1.0, progress: bool = True) -> dict | None:
    """The frontier choice learned from the forks to the top-k frontiers (``frontier_choice="learned"``, its
    weights fit so that the frontier whose fork ended best scores highest), against the best S with the switch
    ``choose_switch`` chose: how often each picks the best fork on houses left out of the fit (5 folds), and both
    run on ``selection``; kept where it has the higher SR (then SPL) and its SPL is within ``spl_tolerance`` of the
    planner alone's. None where the forks explored fewer than two frontiers of a state."""
    from ..recovery.frontier_scorer import fit_frontier_weights

    decisions, ids = fork_frontier_decisions(forks)
    if len({best for _, best in decisions}) < 2:  # nothing to learn: one rank always ends best, or no decision
        return None
    house = dict(zip(forks.instr_id.tolist(), scans.tolist()))
    groups = np.array([house[i] for i in ids])
    folds = {h: k % 5 for k, h in enumerate(sorted(set(groups)))}
    picks = {"score": [], "learned": []}
    for fold in range(5):
        out = [folds[h] == fold for h in groups]
        fit_on = [d for d, o in zip(decisions, out) if not o]
        check = [d for d, o in zip(decisions, out) if o]
        if not check or len({best for _, best in fit_on}) < 2:
            continue
        rates = frontier_pick_rates(check, fit_frontier_weights(fit_on))
        for name in picks:
            picks[name] += [rates[name]] * rates["decisions"]
    weights = fit_frontier_weights(decisions)
    config, model = switch["config"], switch["model"]
    learned = replace(config, frontier_choice="learned", frontier_weights=tuple(float(w) for w in weights))
    runs = {"score": switch["grids"][switch["kind"]]["grid"][switch["grids"][switch["kind"]]["chosen"]],
            "learned": wrapped_run(policy, observations, learned, selection, graphs, max_steps, progress, model)}
    alone = switch["alone"]
    allowed = spl_tolerance is None or runs["learned"]["spl"] >= alone["spl"] - spl_tolerance
    better = (round(runs["learned"]["sr"], 2), round(runs["learned"]["spl"], 2)) > (
        round(runs["score"]["sr"], 2), round(runs["score"]["spl"], 2))
    return {"decisions": len(decisions), "ranks": int(forks.rank.max()) + 1, "weights": [float(w) for w in weights],
            "held_out_picks": {k: float(np.mean(v)) if v else None for k, v in picks.items()},
            "runs": runs, "chosen": "learned" if allowed and better and not switch["off"] else "score",
            "config": learned}


def against_saved(policy: Policy, observations: ObjectObservations, saved: RecoveryConfig, learned: Mapping,
                  selection: Sequence[Episode], graphs: Mapping[str, NavGraph], max_steps: int = 15,
                  progress: bool = True) -> dict:
    """The paper's switch saved for the checkpoint (``saved``, calibrated before) run on ``selection``, beside the
    learned switch's run there (``learned``): the learned one is kept where its SR, then SPL, is higher."""
    run = wrapped_run(policy, observations, saved, selection, graphs, max_steps, progress)
    wins = (round(learned["sr"], 2), round(learned["spl"], 2)) > (round(run["sr"], 2), round(run["spl"], 2))
    return {"confidence_threshold": saved.confidence_threshold, "switch_candidates": saved.switch_candidates,
            "stop_threshold": saved.stop_threshold, "run": run, "kept": "learned" if wins else "saved"}


def keep_learned_switch(checkpoint: str | os.PathLike, model: LearnedSwitch, switch: RecoveryConfig, in_use: bool,
                        chosen_on: str, by: str, fit_on: str, frontier: Mapping | None = None) -> Path:
    """Save ``model`` beside ``checkpoint`` with the settings it was chosen at (``switch``'s OPERATING_FIELDS),
    whichever switch won, so that it can be run (``--switch switch=learned``) and ablated, and the frontier choice
    learned from forks to the top frontiers (``frontier``, as ``choose_frontier`` gives it) whether or not it was
    chosen; ``in_use``: the learned switch won, and the recovery settings become ``switch="learned"`` at those
    settings (what happens after a relocation kept as it was chosen, and the file still saying how). The file it
    wrote."""
    point = {name: getattr(switch, name) for name in OPERATING_FIELDS}
    learned_frontier = {} if frontier is None else {"learned_frontier": {
        "weights": list(frontier["weights"]), "ranks": frontier["ranks"], "chosen": frontier["chosen"] == "learned"}}
    saved = save_learned_switch(checkpoint, model, point, kind_chosen_on=chosen_on, in_use=in_use, fit_on=fit_on,
                                **learned_frontier)
    if in_use:
        own, relocation = split_settings(load_recovery_settings(checkpoint))
        save_recovery_settings(checkpoint, replace(RecoveryConfig(**own), switch="learned", **point), relocation,
                               chosen_on=chosen_on, by=by, **relocation_provenance(checkpoint))
    return saved


def _rank(result: Mapping) -> tuple:
    row = result["grid"][result["chosen"]]
    return (not result["off"], round(row["sr"], 2), round(row["spl"], 2))


def judge_detector(policy: Policy, observations: ObjectObservations, model: LearnedSwitch | None,
                   threshold: float | None, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                   max_steps: int = 15, progress: bool = True, paper: RecoveryConfig | None = None) -> dict:
    """The learned gain (above ``threshold``; where ``model`` is given), the planner's largest confidence beside it,
    and the paper's switch at ``paper``'s operating point (where given), as detectors of "off course" at every step
    of the planner's greedy rollouts on ``episodes``."""
    steps = step_records(policy, observations, episodes, graphs, ForkConfig(perturb=0.0, max_steps=max_steps),
                         progress=progress)
    off, x, ids, at = steps["off_course"], steps["features"], steps["instr_id"], steps["step"]
    confidence = 1 - x[:, 0]  # high where the planner is unsure of every candidate
    auc = roc_auc(confidence, off)
    out = {"confidence_auc": None if np.isnan(auc) else auc, "off_course_share": float(off.mean()),
           "steps": int(len(off))}
    if model is not None:
        out["learned"] = detector(model.gain(x), off, threshold, ids, at)
    if paper is not None:
        out["paper"] = detector(confidence, off, None, ids, at, fires=paper_switch_fires(x, paper))
    return out


def paper_switch_fires(x: np.ndarray, config: RecoveryConfig) -> np.ndarray:
    """Where the paper's switch at ``config`` fires, from the learned switch's features (n, len(FEATURES)): every
    candidate it tests below c_thresh (``switch.should_explore``), which holds where it tests none."""
    unvisited = config.switch_candidates == "unvisited"
    tested = x[:, FEATURES.index("unvisited candidates" if unvisited else "candidates")]
    top = x[:, FEATURES.index("max S_conf unvisited" if unvisited else "max S_conf")]
    return (tested == 0) | (top < config.confidence_threshold)


def switch_markdown(result: Mapping) -> str:
    cv = result["cross_validation"]
    lines = [f"## The learned switch of {result['checkpoint']}", "",
             f"{result['forks']['rows']} forks, one at every step where the planner moved, of "
             f"{result['forks']['episodes']} train episodes (a share {result['forks']['perturb']:g} of them with one "
             f"random move first); exploring won in {result['forks']['wins']}, lost in {result['forks']['loses']} "
             f"and changed nothing in {result['forks']['same']} of those that could explore.",
             "", "The states forked, beside the planner's own on the val splits (off course: > 3 m from the "
             "reference not yet passed; success: of the episode as walked on from there):", "",
             "| states | steps | off course | success |", "|---|---:|---:|---:|"]
    for name, shift in result["forks"]["shift"].items():
        lines.append(f"| train, {name} | {shift['rows']} | {100 * shift['off_course']:.1f}% | "
                     f"{100 * shift['success']:.1f}% |")
    for split, d in result["detector"].items():
        lines.append(f"| {split}, the planner's own | {d['steps']} | {100 * d['off_course_share']:.1f}% | - |")
    lines += ["", "### The kinds, cross-validated over train's houses (5 folds)", "",
             "| kind | AUC of exploring wins | AUC of exploring loses | gain at top 5% | 10% | 20% | 30% |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    for kind, s in cv.items():
        lines.append(f"| {kind} | {s['auc_wins']:.3f} | {s['auc_loses']:.3f} | {s['gain_at_0.05']:+.3f} | "
                     f"{s['gain_at_0.1']:+.3f} | {s['gain_at_0.2']:+.3f} | {s['gain_at_0.3']:+.3f} |")
    alone = result["alone"]
    chosen = result["chosen"]
    # A table saved before the learned switch could take the stop rule has none in its rows.
    stops = any(r.get("stop_threshold") is not None for g in result["grids"].values() for r in g["grid"])
    stop_at = "" if not stops else (", the stop rule off" if chosen.get("stop_threshold") is None
                                    else f", stop at {chosen['stop_threshold']:g}")
    lines += ["", f"### Chosen on {result['chosen_on']} ({result['selection_episodes']} episodes): "
                  f"{result['kind']}, gain above {chosen['gain_threshold']:g}, cap {chosen['max_explorations']}"
                  f"{stop_at}" + (" (off: the planner alone is better)" if result["off"] else ""), "",
              f"The planner alone: SR {alone['sr']:.2f}, SPL {alone['spl']:.2f}. {result['by']}.", "",
              "| kind | gain above | cap |" + (" stop at |" if stops else "")
              + " SR | SPL | TL | fired (episodes) | explorations / episode |",
              "|---|---:|---:|" + ("---:|" if stops else "") + "---:|---:|---:|---:|---:|"]
    for kind, grid in result["grids"].items():
        for r in grid["grid"]:
            lines.append(f"| {kind} | {r['gain_threshold']:g} | {r['max_explorations']} |"
                         + (f" {stop_cell(r.get('stop_threshold'))} |" if stops else "")
                         + f" {r['sr']:.2f} | {r['spl']:.2f} | {r['tl']:.2f} | {r['fired_pct']:.2f}% | "
                         f"{r['explorations_per_episode']} |")
    saved = result.get("saved_switch")
    if saved:
        r = saved["run"]
        stop = "" if saved.get("stop_threshold") is None else f", the stop rule at {saved['stop_threshold']:g}"
        lines += ["", f"The paper's switch saved for the checkpoint before (c_thresh {saved['confidence_threshold']:g} "
                      f"over {saved['switch_candidates']} candidates{stop}), on the same episodes: SR {r['sr']:.2f}, "
                      f"SPL {r['spl']:.2f}, TL {r['tl']:.2f}, fired in {r['fired_pct']:.2f}% of episodes; kept: "
                      f"**{saved['kept']}**."]
    frontier = result.get("frontier")
    if frontier:
        picks = frontier["held_out_picks"]
        lines += ["", f"### The frontier choice learned from forks to the top {frontier['ranks']} frontiers", "",
                  f"{frontier['decisions']} forked states explored two or more frontiers. The fork that ended best "
                  f"(success, then distance to the goal) is the best S's in {_pct(picks['score'])} of them and the "
                  f"learned score's in {_pct(picks['learned'])} (houses left out of the fit, 5 folds). With the "
                  f"chosen switch on {result['chosen_on']}; kept: **{frontier['chosen']}**.", "",
                  "| frontier | SR | SPL | TL | fired (episodes) |", "|---|---:|---:|---:|---:|"]
        for name, r in frontier["runs"].items():
            lines.append(f"| {name} | {r['sr']:.2f} | {r['spl']:.2f} | {r['tl']:.2f} | {r['fired_pct']:.2f}% |")
    return "\n".join(lines) + "\n\n" + detector_markdown(result["detector"])


def paper_detector_markdown(detectors: Mapping[str, Mapping]) -> str:
    """The paper's switch at its operating point (each split's entry holds its c_thresh and candidates) as a
    detector of "off course", per split."""
    point = next(iter(detectors.values()))
    lines = [f"### The paper's switch as a detector (c_thresh {point['confidence_threshold']:g} over "
             f"{point['switch_candidates']} candidates; off course, every step of the planner's greedy rollouts)",
             "", "| split | steps | off course | AUC, 1 - max S_conf | fired (steps) | precision | recall | "
             "steps late |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for split, d in detectors.items():
        lines.append(f"| {split} | {d['steps']} | {100 * d['off_course_share']:.1f}% | "
                     f"{cell(d['confidence_auc'], 3)} | {where_it_fires(d['paper'])} |")
    return "\n".join(lines)


def detector_markdown(detectors: Mapping[str, Mapping]) -> str:
    """The learned switch's gain, and the planner's confidence, as detectors of "off course", per split."""
    lines = ["### The learned switch as a detector (off course, every step of the planner's greedy rollouts)", "",
             "| split | steps | off course | AUC, learned gain | AUC, 1 - max S_conf | fired (steps) | precision | "
             "recall | steps late |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for split, d in detectors.items():
        lines.append(f"| {split} | {d['steps']} | {100 * d['off_course_share']:.1f}% | "
                     f"{cell(d['learned']['auc'], 3)} | {cell(d['confidence_auc'], 3)} | "
                     f"{where_it_fires(d['learned'])} |")
    return "\n".join(lines)


def where_it_fires(m: Mapping) -> str:
    """A detector's cells where it fires (``switch_fit.detector``): fired share, precision, recall, steps late."""
    return (f"{m['fired_pct']:.1f}% | {cell(m['precision'], 3)} | {cell(m['recall'], 3)} | "
            f"{cell(m.get('steps_late'), 2)}")


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100 * value:.1f}%"


def cell(value: float | None, digits: int) -> str:
    return "-" if value is None else f"{value:.{digits}f}"
