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
                progress: bool = True) -> dict:
    """Metrics of ``policy`` wrapped by recovery, with how often the switch fired."""
    agent = RecoveryAgent(policy, observations, config)
    result = evaluate(run_agent(agent, episodes, graphs, max_steps=max_steps, progress=progress), episodes, graphs)
    explorations = [log.explorations for log in agent.logs.values()]
    return {**result.summary, "fired_pct": round(100 * float(np.mean([e > 0 for e in explorations])), 2),
            "explorations_per_episode": round(float(np.mean(explorations)), 3)}


def calibrate_threshold(policy: Policy, observations: ObjectObservations, config: RecoveryConfig,
                        episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                        grid: Sequence[float] = CALIBRATION_GRID, max_steps: int = 15, progress: bool = True,
                        spl_tolerance: float | None = 2.0) -> dict:
    """Run the wrapped policy at each ``c_thresh`` of ``grid``; choose by SR, then SPL (two decimals), then the lower
    threshold (the switch that fires less), among the thresholds whose SPL is at most ``spl_tolerance`` below the
    planner alone's on the same episodes (all of them when None; the best SPL when none is that close). When the
    planner alone has a higher SR than the chosen threshold, the switch is turned off (``"off"``: c_thresh 0 over
    every candidate, which never fires).

    Why the tolerance: SR alone picks a switch that explores in most episodes for a gain within the noise (a better
    confidence fires more: SR +2.6 for SPL -12.5 on val_seen), and the issue's target bounds the SPL loss by 2.
    Why "off": with ``switch_candidates="unvisited"`` even c_thresh 0 fires (once every candidate is visited), so
    without it the grid cannot say that recovery does not pay (on R4R val_seen every threshold lost SR)."""
    rows = [{"confidence_threshold": c,
             **wrapped_run(policy, observations, replace(config, confidence_threshold=c), episodes, graphs,
                           max_steps, progress)} for c in sorted(grid)]
    by = "SR, then SPL, then the lower threshold"
    # The planner alone: the paper's switch at 0 never fires; the grid holds that run when it tests every candidate.
    never = replace(config, confidence_threshold=0.0, switch_candidates="all")
    alone = next((r for r in rows if replace(config, confidence_threshold=r["confidence_threshold"]) == never),
                 None) or wrapped_run(policy, observations, never, episodes, graphs, max_steps, progress)
    result = {"grid": rows, "by": by, "alone": alone}
    allowed = rows
    if spl_tolerance is not None:
        floor = alone["spl"] - spl_tolerance
        allowed = [r for r in rows if r["spl"] >= floor] or [max(rows, key=lambda r: r["spl"])]
        result.update(spl_tolerance=spl_tolerance,
                      by=f"{by}, among those with SPL at most {spl_tolerance:g} below the planner alone's")
    result["by"] += "; off where the planner alone has the higher SR"
    best = max(allowed, key=lambda r: (round(r["sr"], 2), round(r["spl"], 2)))  # max keeps the first of equals
    off = round(alone["sr"], 2) > round(best["sr"], 2)
    return {**result, "chosen": 0.0 if off else best["confidence_threshold"], "off": off}


def calibration_markdown(result: Mapping) -> str:
    task = result["dataset"].upper()
    chosen = "the switch off (the planner alone)" if result["off"] else f"`c_thresh = {result['chosen']}`"
    lines = [f"Chosen on {task} {result['chosen_on']} ({len(result['grid'])} thresholds; {result['by']}): "
             f"{chosen}. Switch settings: {result['switch']}. Reported on {task} "
             f"{result['reported_on']} ({result['unseen_episodes']} episodes).", "",
             "| split | c_thresh | TL | NE | SR | SPL | nDTW | switch fired (episodes) | explorations per episode |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    rows = [(result["chosen_on"], r) for r in result["grid"]]
    rows.append((f"{result['chosen_on']}, the planner alone", {"confidence_threshold": 0.0, **result["alone"]}))
    rows += [(f"{result['reported_on']}, {r['row']}", r) for r in result["report"]]
    for split, r in rows:
        lines.append(f"| {split} | {r['confidence_threshold']} | {r['tl']:.2f} | {r['ne']:.2f} | {r['sr']:.2f} | "
                     f"{r['spl']:.2f} | {r['ndtw']:.2f} | {r['fired_pct']:.2f}% | {r['explorations_per_episode']} |")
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
