"""Upper bounds and ablations of the recovery module around one policy (the neural planner, the heuristic), on the
same episodes: the switch never / always / with a ground-truth confidence / with the policy's own; each score left
out; random, nearest, the planner's own (for a planner over the whole map) and ideal (closest to the goal)
frontiers; sweeps of gamma, the novelty gate, the ``S_act`` gate and the exploration cap; the switch's options; the
frontier-score options; the paper against the released code.

Every row: SR, SPL, TL, nDTW, the share of episodes where the switch fired, explorations per episode, episodes
helped and hurt against the policy alone (the "never" row), and the AUC of the confidence the switch read.
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ..agents.policy import Policy
from ..agents.recovery_agent import CONFIG_FIELDS, RecoveryAgent
from ..data.r2r import Episode
from ..env.batch import Observation
from ..env.graph import NavGraph
from ..eval.evaluate import evaluate
from ..eval.runner import run_agent
from ..features.provider import ObjectObservations
from ..recovery import RecoveryConfig
from ..recovery.config import SCORES
from ..recovery.learned_switch import LearnedSwitch
from ..recovery.targets import off_course, remaining_reference
from .confidence_study import confidence_study, roc_auc
from .forks import ForkConfig, step_records
from .step_log import greedy_steps

GROUPS = ("switch", "scores", "choice", "gamma", "novelty gate", "S_act gate", "cap", "switch options",
          "score options", "variant")
SYMBOLS = {"action": "S_act", "recency": "S_recency", "novelty": "S_novel", "alignment": "S_align"}


@dataclass(frozen=True)
class Ablation:
    name: str
    group: str
    config: RecoveryConfig
    true_confidence: bool = False  # the switch reads the ground truth: is this candidate on course
    ideal_frontier: bool = False  # the target is the candidate frontier closest to the goal


@dataclass(frozen=True)
class Learned:
    """What ``study switch`` saved beside a checkpoint: the switch's model and the settings it runs with (``base``
    itself where it is the switch in use), and the frontier choice learned from forks to the top frontiers (its
    weights; None where the forks went to the best ``S`` only)."""
    switch: LearnedSwitch
    config: RecoveryConfig
    frontier_weights: tuple[float, ...] | None = None


def ablations(base: RecoveryConfig, whole_map: bool = False, learned: Learned | None = None) -> list[Ablation]:
    """The rows, around ``base`` (the settings the agent runs with); ``whole_map``: the policy scores every node of
    its map (``PolicyOutput.node_scores``), so the planner's own choice of frontier is a row too; ``learned``: what
    the learned switch's study saved, whose rows are added."""
    r = replace
    paper = r(base, switch="threshold")
    # The truth is 0 or 1, so any c_thresh in (0, 1] reads it alike: the bound does not hang on the saved one (at
    # c_thresh 0 it could never fire), nor on a saved stop rule, which would stop where the truth says explore.
    truth = r(paper, confidence_threshold=0.5, stop_threshold=None)
    # c_thresh 0 over every candidate never fires (over the unvisited ones it still would, once all are visited).
    rows = [Ablation("never (the policy alone)", "switch", r(paper, confidence_threshold=0.0, switch_candidates="all")),
            Ablation("always (c_thresh 1)", "switch", r(paper, confidence_threshold=1.0, stop_threshold=None)),
            Ablation("ground-truth confidence", "switch", truth, true_confidence=True),
            Ablation(_own(r(paper, confidence_threshold=0.5)), "switch", r(paper, confidence_threshold=0.5))]
    if paper.confidence_threshold != 0.5:
        rows.append(Ablation(_own(paper), "switch", paper))
    if learned is not None:
        switch = learned.config
        rows += [Ablation(f"learned switch (gain above {switch.gain_threshold:g}{_stop(switch)})", "switch", switch),
                 Ablation("learned switch and ideal frontier", "choice", switch, ideal_frontier=True)]
        if learned.frontier_weights is not None:
            rows.append(Ablation("learned frontier choice (from forks to the top frontiers)", "choice",
                                 r(base, frontier_choice="learned", frontier_weights=learned.frontier_weights)))
    rows += [Ablation(f"without {SYMBOLS[s]}", "scores", scored(base, dropped=(s,))) for s in SCORES]
    rows += [Ablation("random frontier", "choice", r(base, frontier_choice="random")),
             Ablation("nearest frontier", "choice", r(base, frontier_choice="nearest")),
             *([Ablation("the planner's frontier (its scores over the map now)", "choice",
                         r(base, frontier_choice="planner"))] if whole_map else []),
             Ablation("ideal frontier (closest to the goal)", "choice", base, ideal_frontier=True),
             Ablation("ground-truth confidence and ideal frontier", "choice", truth, True, True)]
    rows += [Ablation(f"gamma {g}", "gamma", scored(base, gamma=g)) for g in (0.0, 0.05, 0.1, 0.2, 0.5)]
    rows += [Ablation(f"novelty gate {g}", "novelty gate", scored(base, novelty_gate=g)) for g in (1.25, 1.5, 2.0, 3.0)]
    rows += [Ablation(f"S_act gate {g}", "S_act gate", scored(base, alignment_min_action=g)) for g in (0.1, 0.3, 0.5)]
    rows += [Ablation(f"cap {c}", "cap", r(base, max_explorations=c)) for c in (1, 2, None)]
    rows += [Ablation("reads unvisited candidates only", "switch options", r(base, switch_candidates="unvisited")),
             *([Ablation("without the stop rule", "switch options", r(base, stop_threshold=None))]
               if base.stop_threshold is not None else []),
             Ablation("cooldown 2", "switch options", r(base, cooldown=2)),
             Ablation("free routes", "switch options", r(base, free_routes=True)),
             Ablation("free routes, cap 1", "switch options", r(base, free_routes=True, max_explorations=1))]
    rows += [Ablation("unit vectors in S_align", "score options", scored(base, alignment_vectors="unit")),
             Ablation("DTW over the warping path", "score options", scored(base, dtw_denominator="warping_path")),
             Ablation("S_novel against the current viewpoint", "score options",
                      scored(base, novelty_reference="current"))]
    switch = {name: getattr(base, name) for name in CONFIG_FIELDS}
    rows += [Ablation("paper", "variant", base),
             Ablation("released code", "variant", RecoveryConfig.released(**switch))]
    return rows


def _own(config: RecoveryConfig) -> str:
    return f"own confidence (c_thresh {config.confidence_threshold}{_stop(config)})"


def _stop(config: RecoveryConfig) -> str:
    return "" if config.stop_threshold is None else f", stop at {config.stop_threshold:g}"


def scored(config: RecoveryConfig, **changes) -> RecoveryConfig:
    """``config`` with its frontier scores changed."""
    return replace(config, scores=replace(config.scores, **changes))

class TrueConfidence:
    """``policy`` with its S_conf replaced by the truth: 1 for a candidate within 3 m of the reference path not yet
    passed (the "on course" of `study confidence`), 0 otherwise and for candidates already stood on."""

    def __init__(self, policy: Policy, graphs: Mapping[str, NavGraph]):
        self.policy, self.graphs, self.name = policy, graphs, policy.name

    def reset(self, observations: Sequence[Observation]) -> None:
        self.policy.reset(observations)
        self.visited = {o.instr_id: set() for o in observations}
        self.reference = {o.instr_id: [self.graphs[o.scan].node(v) for v in o.episode.path] for o in observations}

    def evaluate(self, observations: Sequence[Observation]):
        outputs = self.policy.evaluate(observations)
        for k, (o, out) in enumerate(zip(observations, outputs)):
            if o.done:
                continue
            visited = self.visited[o.instr_id]
            visited.add(o.node)
            remaining = remaining_reference(self.reference[o.instr_id], visited)
            distances = self.graphs[o.scan].distances
            truth = [0.0 if c.ix in visited else float(not off_course(distances[c.ix, remaining].min()))
                     for c in o.candidates]
            outputs[k] = replace(out, confidences=np.array(truth))
        return outputs


def closest_to_goal(graphs: Mapping[str, NavGraph]):
    """The ideal frontier oracle of an episode: the candidate frontier with the least geodesic distance to the goal."""
    def oracle_for(o: Observation):
        graph = graphs[o.scan]
        goal = graph.node(o.episode.goal)
        return lambda frontiers: min(frontiers, key=lambda f: graph.distances[graph.node(f), goal])
    return oracle_for


def run_ablations(policy: Policy, observations: ObjectObservations, base: RecoveryConfig,
                  episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], max_steps: int = 15,
                  progress: bool = True, whole_map: bool = False, learned: Learned | None = None,
                  groups: Sequence[str] | None = None) -> list[dict]:
    """One row per ablation on ``episodes`` (``whole_map`` and ``learned`` as in ``ablations``; ``groups``: only
    the rows of these groups, and the policy alone); rows with the same settings are run once."""
    auc = confidence_study(greedy_steps(policy, episodes, graphs, max_steps, progress=progress))["auc_on_course"]
    learned_auc = None
    if learned is not None:  # the learned switch reads its gain: high where the agent is off course
        steps = step_records(policy, observations, episodes, graphs, ForkConfig(perturb=0.0, max_steps=max_steps),
                             progress=progress)
        learned_auc = round(roc_auc(learned.switch.gain(steps["features"]), steps["off_course"]), 4)
    done: dict[tuple, dict] = {}
    baseline: dict[str, float] | None = None
    out = []
    rows = ablations(base, whole_map, learned)
    for row in [r for i, r in enumerate(rows) if i == 0 or groups is None or r.group in groups]:
        key = (row.config, row.true_confidence, row.ideal_frontier)
        if key not in done:
            wrapped = TrueConfidence(policy, graphs) if row.true_confidence else policy
            agent = RecoveryAgent(wrapped, observations, row.config,
                                  closest_to_goal(graphs) if row.ideal_frontier else None,
                                  learned=None if learned is None else learned.switch)
            result = evaluate(run_agent(agent, episodes, graphs, max_steps=max_steps, progress=progress), episodes,
                              graphs)
            sr = dict(zip(result.instr_ids, result.metrics["sr"]))
            baseline = baseline or sr  # the first row never fires: the policy alone
            explorations = [log.explorations for log in agent.logs.values()]
            done[key] = {**{k: round(v, 2) for k, v in result.summary.items() if k in ("sr", "spl", "tl", "ndtw")},
                         "fired_pct": round(100 * float(np.mean([e > 0 for e in explorations])), 2),
                         "explorations_per_episode": round(float(np.mean(explorations)), 3),
                         "helped": int(sum(sr[i] > baseline[i] for i in sr)),
                         "hurt": int(sum(sr[i] < baseline[i] for i in sr)),
                         "auc": 1.0 if row.true_confidence else learned_auc if row.config.switch == "learned"
                         else auc}
        out.append({"name": row.name, "group": row.group, **done[key]})
    return out


def ablations_markdown(results: Mapping[str, Mapping[str, list[dict]]], episodes: Mapping[str, int]) -> str:
    lines = []
    for agent, splits in results.items():
        for split, rows in splits.items():
            lines += [f"### {agent}, {split} ({episodes[split]} episodes)", "",
                      "| group | row | SR | SPL | TL | nDTW | fired (episodes) | explorations / episode | helped | "
                      "hurt | confidence AUC |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
            for r in rows:
                lines.append(f"| {r['group']} | {r['name']} | {r['sr']:.2f} | {r['spl']:.2f} | {r['tl']:.2f} | "
                             f"{r['ndtw']:.2f} | {r['fired_pct']:.2f}% | {r['explorations_per_episode']} | "
                             f"{r['helped']} | {r['hurt']} | {r['auc']} |")
            lines.append("")
    return "\n".join(lines)
