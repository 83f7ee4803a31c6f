"""The recovery module around a training-free policy: the same episodes with and without recovery, how often the
switch fired, and the episodes where recovery helped (failure became success) or hurt (the reverse)."""

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from ..agents.heuristic import HeuristicConfig, LandmarkPolicy
from ..agents.policy import Policy, PolicyAgent
from ..agents.recovery_agent import RecoveryAgent
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..eval.evaluate import evaluate
from ..eval.runner import run_agent
from ..features.provider import ObjectObservations
from ..recovery import RecoveryConfig
from ..recovery.learned_switch import LearnedSwitch
from .tables import stop_cell


def recovery_study(episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], observations: ObjectObservations,
                   heuristic: HeuristicConfig, recovery: RecoveryConfig = RecoveryConfig(), max_steps: int = 15,
                   progress: bool = True) -> dict:
    base_agent = PolicyAgent(LandmarkPolicy(observations, heuristic))
    rec_agent = RecoveryAgent(LandmarkPolicy(observations, heuristic), observations, recovery)
    base = evaluate(run_agent(base_agent, episodes, graphs, max_steps=max_steps, progress=progress), episodes, graphs)
    rec = evaluate(run_agent(rec_agent, episodes, graphs, max_steps=max_steps, progress=progress), episodes, graphs)
    sr_base = dict(zip(base.instr_ids, base.metrics["sr"]))
    sr_rec = dict(zip(rec.instr_ids, rec.metrics["sr"]))
    fired = [iid for iid, log in rec_agent.logs.items() if log.explorations > 0]
    helped = [iid for iid in fired if sr_rec[iid] > sr_base[iid]]
    hurt = [iid for iid in fired if sr_rec[iid] < sr_base[iid]]
    n = len(episodes)
    return {
        "without_recovery": base.summary,
        "with_recovery": rec.summary,
        "switch": {
            "explorations": int(sum(log.explorations for log in rec_agent.logs.values())),
            "episodes_where_it_fired": len(fired),
            "episodes_where_it_fired_pct": round(100 * len(fired) / max(n, 1), 2),
            "mean_explorations_per_episode": round(float(np.mean([log.explorations for log in
                                                                   rec_agent.logs.values()])), 3),
            "helped": len(helped), "hurt": len(hurt),
            "sr_where_fired_without": round(100 * float(np.mean([sr_base[i] for i in fired])), 2) if fired else None,
            "sr_where_fired_with": round(100 * float(np.mean([sr_rec[i] for i in fired])), 2) if fired else None,
            "examples_helped": helped[:5], "examples_hurt": hurt[:5],
        },
    }


def study_markdown(results: Mapping[str, dict]) -> str:
    lines = ["| split | recovery | TL | NE | SR | SPL | nDTW | switch fired (episodes) | helped | hurt |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for split, r in results.items():
        sw = r["switch"]
        for label, key in (("no", "without_recovery"), ("yes", "with_recovery")):
            m = r[key]
            extra = (f"{sw['episodes_where_it_fired']} ({sw['episodes_where_it_fired_pct']}%) | {sw['helped']} | "
                     f"{sw['hurt']}" if label == "yes" else "- | - | -")
            lines.append(f"| {split} | {label} | {m['tl']:.2f} | {m['ne']:.2f} | {m['sr']:.2f} | {m['spl']:.2f} | "
                         f"{m['ndtw']:.2f} | {extra} |")
    return "\n".join(lines)


# c_thresh = 0 fires only when no candidate is tested (S_conf < 0 cannot hold): with the paper's switch, which tests
# every candidate, that is the planner alone; with switch_candidates="unvisited", it explores once every candidate has
# been visited.
CALIBRATION_GRID = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)


def wrapped_run(policy: Policy, observations: ObjectObservations, config: RecoveryConfig,
                episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], max_steps: int = 15,
                progress: bool = True, learned: LearnedSwitch | None = None) -> dict:
    """Metrics of ``policy`` wrapped by recovery (``learned``: the model of a learned switch), with how often the
    switch fired."""
    agent = RecoveryAgent(policy, observations, config, learned=learned)
    result = evaluate(run_agent(agent, episodes, graphs, max_steps=max_steps, progress=progress), episodes, graphs)
    explorations = [log.explorations for log in agent.logs.values()]
    return {**result.summary, "fired_pct": round(100 * float(np.mean([e > 0 for e in explorations])), 2),
            "explorations_per_episode": round(float(np.mean(explorations)), 3)}


def calibrate_threshold(policy: Policy, observations: ObjectObservations, config: RecoveryConfig,
                        episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                        grid: Sequence[float] = CALIBRATION_GRID, max_steps: int = 15, progress: bool = True,
                        spl_tolerance: float | None = 2.0, stops: Sequence[float] = ()) -> dict:
    """``calibrate_switch`` over ``c_thresh``: ``config`` at each threshold of ``grid``, the lower threshold (the
    switch that fires less) winning ties; ``"chosen"`` is the threshold (0 when the switch is off). With ``stops``,
    each threshold is also crossed with the stop rule at each of these stop probabilities (``stop_threshold``), the
    rule off first, so that equals keep the switch without it, then the lower probability; ``"chosen_stop"`` is the
    chosen row's (None when the switch is off)."""
    grid, rules = sorted(grid), [None, *sorted(stops)] if stops else [config.stop_threshold]
    labels = [{"confidence_threshold": c, **({"stop_threshold": p} if stops else {})} for c in grid for p in rules]
    ties = "the lower threshold" + (", then the stop rule off, then the lower stop probability" if stops else "")
    result = calibrate_switch(policy, observations, [(label, replace(config, **label)) for label in labels],
                              episodes, graphs, max_steps, progress, spl_tolerance, ties=ties)
    row = labels[result["chosen"]]
    return {**result, "chosen": 0.0 if result["off"] else row["confidence_threshold"],
            "chosen_stop": None if result["off"] else row.get("stop_threshold", config.stop_threshold)}


def calibrate_switch(policy: Policy, observations: ObjectObservations,
                     rows: Sequence[tuple[Mapping, RecoveryConfig]], episodes: Sequence[Episode],
                     graphs: Mapping[str, NavGraph], max_steps: int = 15, progress: bool = True,
                     spl_tolerance: float | None = 2.0, ties: str = "the earlier row",
                     learned: LearnedSwitch | None = None) -> dict:
    """Run the wrapped policy with each switch of ``rows`` (a label, e.g. ``{"confidence_threshold": 0.2}``, and
    its config); choose by SR, then SPL (two decimals), then the earlier row (``ties`` names it in the rule's
    text), among the rows whose SPL is at most ``spl_tolerance`` below the policy alone's on the same episodes (all
    of them when None; the best SPL when none is that close). ``"chosen"`` is the row's index; when the policy
    alone has a higher SR than that row, the switch is turned off (``"off"``: c_thresh 0 over every candidate,
    which never fires).

    Why the tolerance: SR alone picks a switch that explores in most episodes for a gain within the noise (a better
    confidence fires more: SR +2.6 for SPL -12.5 on val_seen), and the issue's target bounds the SPL loss by 2.
    Why "off": with ``switch_candidates="unvisited"`` even c_thresh 0 fires (once every candidate is visited), so
    without it the grid cannot say that recovery does not pay (on R4R val_seen every threshold lost SR)."""
    runs = [{**label, **wrapped_run(policy, observations, config, episodes, graphs, max_steps, progress, learned)}
            for label, config in rows]
    by = f"SR, then SPL, then {ties}"
    # The policy alone: the paper's switch at 0 never fires; the grid may hold that run already.
    never = replace(rows[0][1], switch="threshold", confidence_threshold=0.0, switch_candidates="all")
    alone = next((r for r, (_, config) in zip(runs, rows) if config == never), None) or wrapped_run(
        policy, observations, never, episodes, graphs, max_steps, progress)
    result = {"grid": runs, "by": by, "alone": alone}
    allowed = list(range(len(runs)))
    if spl_tolerance is not None:
        floor = alone["spl"] - spl_tolerance
        allowed = [i for i in allowed if runs[i]["spl"] >= floor] or [max(allowed, key=lambda i: runs[i]["spl"])]
        result.update(spl_tolerance=spl_tolerance,
                      by=f"{by}, among those with SPL at most {spl_tolerance:g} below the planner alone's")
    result["by"] += "; off where the planner alone has the higher SR"
    best = max(allowed, key=lambda i: (round(runs[i]["sr"], 2), round(runs[i]["spl"], 2)))  # the first of equals
    off = round(alone["sr"], 2) > round(runs[best]["sr"], 2)
    return {**result, "chosen": best, "off": off}


# The heuristic's switches: which candidates the test reads, where to explore (the paper's S, the nearest frontier,
# the one given the highest S_conf), whether the route is charged to its five planned moves, and c_thresh; the
# paper's choices first, so that they win ties. c_thresh 0 over every candidate never fires: that is the policy alone.
HEURISTIC_CANDIDATES = ("all", "unvisited")
HEURISTIC_CHOICES = ("score", "nearest", "confidence")
HEURISTIC_FREE_ROUTES = (False, True)


def heuristic_switch_grid(base: RecoveryConfig, thresholds: Sequence[float] = CALIBRATION_GRID
                          ) -> list[tuple[dict, RecoveryConfig]]:
    """(label, config) for every switch of the heuristic's calibration, each ``base`` with the label's fields."""
    labels = [{"switch_candidates": candidates, "frontier_choice": choice, "free_routes": free,
               "confidence_threshold": c}
              for candidates in HEURISTIC_CANDIDATES for choice in HEURISTIC_CHOICES for free in HEURISTIC_FREE_ROUTES
              for c in sorted(thresholds) if not (candidates == "all" and c == 0)]
    return [(label, replace(base, **label)) for label in labels]


def calibrate_heuristic_switch(policy: Policy, observations: ObjectObservations, base: RecoveryConfig,
                               seen: Sequence[Episode], unseen: Sequence[Episode], graphs: Mapping[str, NavGraph],
                               thresholds: Sequence[float] = CALIBRATION_GRID, max_steps: int = 15,
                               progress: bool = True, spl_tolerance: float | None = 2.0) -> dict:
    """``calibrate_switch`` over ``heuristic_switch_grid`` on ``seen``; ``"switch"`` the chosen fields (the paper's
    switch at 0, which never fires, when it is off); the policy alone and the chosen switch reported on ``unseen``."""
    rows = heuristic_switch_grid(base, thresholds)
    result = calibrate_switch(policy, observations, rows, seen, graphs, max_steps, progress, spl_tolerance)
    label = rows[result["chosen"]][0]
    if result["off"]:
        label = {**label, "confidence_threshold": 0.0, "switch_candidates": "all"}
    chosen = replace(base, **label)
    never = replace(chosen, confidence_threshold=0.0, switch_candidates="all")
    report = [{"row": row, **wrapped_run(policy, observations, config, unseen, graphs, max_steps, progress)}
              for row, config in (("the policy alone", never), ("chosen", chosen))]
    return {**result, "policy": "heuristic", "switch": label, "reported_on": "val_unseen",
            "unseen_episodes": len(unseen), "report": report}


def switch_calibration_markdown(result: Mapping) -> str:
    """The heuristic's calibration: one row per switch on the split it was chosen on, then the report."""
    task, keys = result["dataset"].upper(), list(result["switch"])
    chosen = "the switch off (the policy alone)" if result["off"] else f"`{result['switch']}`"
    lines = [f"Chosen on {task} {result['chosen_on']} ({len(result['grid'])} switches; {result['by']}): {chosen}. "
             f"Reported on {task} {result['reported_on']} ({result['unseen_episodes']} episodes).", "",
             "| split | " + " | ".join(keys) + " | TL | NE | SR | SPL | nDTW | switch fired (episodes) | "
             "explorations per episode |", "|---|" + "---|" * len(keys) + "---:|" * 7]
    alone = {**result["alone"], "switch_candidates": "all", "confidence_threshold": 0.0}
    rows = [(result["chosen_on"], r) for r in result["grid"]] + [(f"{result['chosen_on']}, the policy alone", alone)]
    rows += [(f"{result['reported_on']}, {r['row']}", {**(result["switch"] if r["row"] == "chosen" else alone), **r})
             for r in result["report"]]
    for split, r in rows:
        lines.append(f"| {split} | " + " | ".join(str(r.get(k, "-")) for k in keys) + f" | {r['tl']:.2f} | "
                     f"{r['ne']:.2f} | {r['sr']:.2f} | {r['spl']:.2f} | {r['ndtw']:.2f} | {r['fired_pct']:.2f}% | "
                     f"{r['explorations_per_episode']} |")
    return "\n".join(lines)


def calibration_markdown(result: Mapping) -> str:
    task = result["dataset"].upper()
    stops = any("stop_threshold" in r for r in result["grid"])  # the grid crossed c_thresh with the stop rule
    chosen = "the switch off (the planner alone)" if result["off"] else f"`c_thresh = {result['chosen']}`" + (
        f", the stop rule {stop_cell(result['chosen_stop'])}" if stops else "")
    grid = f"{len(result['grid'])} " + ("switches" if stops else "thresholds")
    lines = [f"Chosen on {task} {result['chosen_on']} ({grid}; {result['by']}): "
             f"{chosen}. Switch settings: {result['switch']}. Reported on {task} "
             f"{result['reported_on']} ({result['unseen_episodes']} episodes).", "",
             "| split | c_thresh |" + (" stop at |" if stops else "") + " TL | NE | SR | SPL | nDTW | "
             "switch fired (episodes) | explorations per episode |",
             "|---|---:|" + ("---:|" if stops else "") + "---:|---:|---:|---:|---:|---:|---:|"]
    rows = [(result["chosen_on"], r) for r in result["grid"]]
    rows.append((f"{result['chosen_on']}, the planner alone", {"confidence_threshold": 0.0, **result["alone"]}))
    rows += [(f"{result['reported_on']}, {r['row']}", r) for r in result["report"]]
    for split, r in rows:
        stop = f" {stop_cell(r.get('stop_threshold'))} |" if stops else ""
        lines.append(f"| {split} | {r['confidence_threshold']} |{stop} {r['tl']:.2f} | {r['ne']:.2f} | "
                     f"{r['sr']:.2f} | {r['spl']:.2f} | {r['ndtw']:.2f} | {r['fired_pct']:.2f}% | "
                     f"{r['explorations_per_episode']} |")
    if "frontier_scorer" in result:
        lines += ["", _scorer_markdown(result["frontier_scorer"])]
    return "\n".join(lines)


def _scorer_markdown(scorer: Mapping) -> str:
    rules = ("score", "nearest", "planner", "learned")
    lines = [f"The learned frontier choice: fit on the explorations of {scorer['train_episodes']} train instructions "
             f"(the paper's choice at c_thresh {scorer['collected_at']}), checked on {scorer['held_out_episodes']} "
             "val_seen ones. Share of explorations where each rule picks the frontier closest to the goal (metres "
             "its pick leaves beyond that one's):", "",
             "| explorations | " + " | ".join(rules) + " |", "|---|" + "---:|" * len(rules)]
    for part in ("train", "held_out"):
        row = scorer[part]
        cells = [f"{row[r]['picks_closest']:.1%} ({row[r]['extra_metres']:.2f} m)" for r in rules]
        lines.append(f"| {part.replace('_', '-')} ({row['decisions']}) | " + " | ".join(cells) + " |")
    lines += ["", "Weights: " + ", ".join(f"{n} {w:+.3f}" for n, w in zip(scorer["features"], scorer["weights"]))]
    return "\n".join(lines)
