"""Fitting the learned frontier choice (``frontier_choice="learned"``, recovery.frontier_scorer) on a planner's own
recovery decisions: run the wrapped planner on train episodes with the paper's choice, keep every decision's
frontiers and which of them is closest to the goal, fit the weights, and say how often each way of choosing picks
that frontier on the train decisions and on held-out ones."""

from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from ..agents.policy import Policy
from ..agents.recovery_agent import RecoveryAgent
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..eval.runner import run_agent
from ..features.provider import ObjectObservations
from ..recovery import RecoveryConfig
from ..recovery.config import LEARNED_FEATURES
from ..recovery.frontier_scorer import fit_frontier_weights, frontier_features

COLLECT_THRESHOLD = 0.5  # c_thresh of the collecting runs: the switch fires often, so decisions are many
Decision = tuple[np.ndarray, int, np.ndarray]  # features (n, k), the frontier to pick, metres to the goal (n,)


def frontier_decisions(policy: Policy, observations: ObjectObservations, config: RecoveryConfig,
                       episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], max_steps: int = 15,
                       progress: bool = True) -> list[Decision]:
    """Every exploration of ``policy`` wrapped with ``config`` on ``episodes``: its frontiers' features, the index of
    the one with the least geodesic distance to the goal, and each one's distance."""
    agent = RecoveryAgent(policy, observations, config)
    run_agent(agent, episodes, graphs, max_steps=max_steps, progress=progress)
    out = []
    for episode in episodes:
        graph = graphs[episode.scan]
        goal = graph.node(episode.goal)
        for decision in agent.logs[episode.instr_id].decisions:
            ranked = decision.selection.ranked
            metres = np.array([graph.distances[graph.node(f.node), goal] for f in ranked])
            out.append((frontier_features(ranked), int(np.argmin(metres)), metres))
    return out


def _choices(decisions: Sequence[Decision], weights: np.ndarray) -> dict:
    """How often each way of choosing picks the frontier closest to the goal, and the metres it leaves to the goal
    beyond that frontier's, over the decisions with more than one frontier."""
    distance, planner = LEARNED_FEATURES.index("log(1 + metres)"), LEARNED_FEATURES.index("log planner score")
    rules = {"score": lambda x: 0, "nearest": lambda x: int(np.argmin(x[:, distance])),
             "planner": lambda x: int(np.argmax(x[:, planner])), "learned": lambda x: int(np.argmax(x @ weights))}
    usable = [(x, best, m) for x, best, m in decisions if len(x) > 1]
    out = {"decisions": len(usable)}
    for name, rule in rules.items():
        picks = [(rule(x), best, m) for x, best, m in usable]
        out[name] = {"picks_closest": round(float(np.mean([p == b for p, b, _ in picks])), 4) if picks else None,
                     "extra_metres": round(float(np.mean([m[p] - m[b] for p, b, m in picks])), 3) if picks else None}
    return out


def fit_frontier_scorer(policy: Policy, observations: ObjectObservations, config: RecoveryConfig,
                        train: Sequence[Episode], held_out: Sequence[Episode], graphs: Mapping[str, NavGraph],
                        max_steps: int = 15, progress: bool = True) -> tuple[RecoveryConfig, dict]:
    """``config`` with ``frontier_choice="learned"`` and weights fit on the decisions of ``train`` (collected with
    the paper's choice at c_thresh ``COLLECT_THRESHOLD``), and a report on those and on ``held_out``'s decisions."""
    collect = replace(config, frontier_choice="score", frontier_weights=None, confidence_threshold=COLLECT_THRESHOLD)
    fit_on = frontier_decisions(policy, observations, collect, train, graphs, max_steps, progress)
    weights = fit_frontier_weights([(x, best) for x, best, _ in fit_on])
    check = frontier_decisions(policy, observations, collect, held_out, graphs, max_steps, progress)
    report = {"features": list(LEARNED_FEATURES), "weights": [round(float(w), 6) for w in weights],
              "collected_at": COLLECT_THRESHOLD, "train_episodes": len(train), "held_out_episodes": len(held_out),
              "train": _choices(fit_on, weights), "held_out": _choices(check, weights)}
    return replace(config, frontier_choice="learned", frontier_weights=tuple(float(w) for w in weights)), report
