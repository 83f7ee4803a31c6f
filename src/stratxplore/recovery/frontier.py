"""Frontier selection: rank the frontiers of the action memory and pick where to explore.

1. candidates: frontiers with ``t_obs < t`` (not the neighbours just offered to the planner);
2. ``S_act``: the summed action scores on a frontier's incoming edges;
3. ``S_recency = exp(gamma (t_obs - t))``;
4. ``S_novel``: the frontier's knowledge against the scene-object memory;
5. ``S_align = exp(-DTW(K_path, K_entities) / (|K_path| |K_entities|))`` along the shortest known path from the start
   to the frontier, only for frontiers with ``S_act > 0.5`` (others get 0);
6. ``S = S_act * S_recency * (S_novel + S_align)``, normalised; the best frontier is the target.

Ties go to the larger ``S_act * S_recency``, then the more recent, then the earlier discovered frontier.
"""

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .action_memory import ActionMemory
from .config import ScoreConfig
from .scene_memory import SceneObjectMemory
from .scores import (
    alignment_score,
    dtw_next_row,
    dtw_with_steps,
    euclidean_costs,
    frontier_score,
    l2_novelty_score,
    normalise,
    novelty_scores,
    recency_score,
    unit_rows,
    warping_alignment_score,
)


@dataclass(frozen=True)
class FrontierScore:
    node: str
    t_obs: int
    action: float  # S_act
    recency: float  # S_recency
    novelty: float  # S_novel
    alignment: float  # S_align (0 when not aligned)
    score: float  # S
    probability: float  # S normalised over the candidates
    # What else the module knows of the frontier, for frontier_choice="learned" (not in the paper's S):
    distance: float = 0.0  # metres from the current node along the known graph
    confidence: float = 0.0  # S_conf the planner gave it when it was last a candidate
    planner: float = 0.0  # a whole-map planner's score of it now (StepInput.frontier_scores; 0 when none)


@dataclass(frozen=True)
class FrontierSelection:
    ranked: list[FrontierScore]  # best first
    target: str | None  # None when there is no frontier to explore
    path: list[str]  # the known route from the current node to the target, both included ([] without a target)


def select_frontier(memory: ActionMemory, scene: SceneObjectMemory, entities: np.ndarray, t: int, start: str,
                    current: str, config: ScoreConfig = ScoreConfig(),
                    frontier_scores: Mapping[str, float] | None = None) -> FrontierSelection:
    """``entities``: (m, D) embeddings of the instruction's landmarks, in order (m may be 0); ``frontier_scores``:
    a whole-map planner's scores now (kept in ``FrontierScore.planner``)."""
    nodes = memory.nodes
    # Only frontiers the agent can walk to in its known graph: after a relocation (a kidnapping) the part it came
    # from may be cut off.
    metres, reachable = memory.shortest_paths(current)
    candidates = [f for f in memory.frontiers() if nodes[f].t_obs < t and f in reachable]
    if not candidates:
        return FrontierSelection([], None, [])
    action = np.array([memory.action_score(f) for f in candidates])
    recency = np.array([recency_score(nodes[f].t_obs, t, config.gamma) for f in candidates])
    knowledge = np.array([memory.knowledge(f) for f in candidates]).reshape(len(candidates), -1)
    reference = memory.knowledge(current) if config.novelty_reference == "current" else scene.total
    if config.novelty_measure == "l2":
        novelty = np.array([l2_novelty_score(k, reference) for k in knowledge])
    else:
        novelty = novelty_scores(knowledge, reference, scene.novelty_cap)
    decayed = normalise(action * recency)
    if config.alignment_gate == "decayed_action":
        aligned = decayed > config.decayed_action_min
    else:
        aligned = action > config.alignment_min_action
    alignment = _alignments(memory, entities, start, candidates, knowledge, aligned, config)
    dropped = set(config.dropped)
    kept_action = np.ones(len(action)) if "action" in dropped else action
    kept_recency = np.ones(len(recency)) if "recency" in dropped else recency
    kept_novelty = np.zeros(len(novelty)) if "novelty" in dropped else novelty
    kept_alignment = np.zeros(len(alignment)) if "alignment" in dropped else alignment
    base = normalise(kept_action * kept_recency) if config.recency_in_action else kept_action * kept_recency
    score = np.array([frontier_score(b, 1.0, n, a) for b, n, a in zip(base, kept_novelty, kept_alignment)])
    if {"novelty", "alignment"} <= dropped:
        score = base  # S = S_act * S_recency alone
    prob = normalise(score)
    order = sorted(range(len(candidates)), key=lambda i: (-score[i], -action[i] * recency[i],
                                                          -nodes[candidates[i]].t_obs, nodes[candidates[i]].order))
    now = frontier_scores or {}
    ranked = [FrontierScore(candidates[i], nodes[candidates[i]].t_obs, float(action[i]), float(recency[i]),
                            float(novelty[i]), float(alignment[i]), float(score[i]), float(prob[i]),
                            float(metres[candidates[i]]), nodes[candidates[i]].confidence,
                            float(now.get(candidates[i], 0.0))) for i in order]
    target = ranked[0].node
    path = memory.path(current, target, reachable)
    return FrontierSelection(ranked, target, path)


def _alignments(memory, entities, start, candidates, knowledge, aligned, config) -> np.ndarray:
    """S_align of each candidate. The DTW rows of a shared path prefix are computed once: the known shortest
    paths from the start form a tree, and a frontier's table is its parent's rows plus its own last row."""
    out = np.zeros(len(candidates))
    if len(entities) == 0 or not aligned.any():
        return out
    dist, parent = memory.shortest_paths(start)
    targets = [i for i in range(len(candidates)) if aligned[i] and (candidates[i] == start or candidates[i] in parent)]
    if not targets:  # after a relocation the aligned frontiers may have no known path from the start
        return out
    # Every visited node on the paths to the aligned frontiers, parents first (nearer the start), then one batch
    # of Euclidean costs against the entities.
    prefix = _path_prefix([candidates[i] for i in targets], start, parent, dist)
    index = {v: k for k, v in enumerate(prefix)}
    vectors = np.array([memory.knowledge(v) for v in prefix] + [knowledge[i] for i in targets])
    vectors = vectors.reshape(len(vectors), -1)
    if config.alignment_vectors == "unit":
        vectors, entities = unit_rows(vectors), unit_rows(entities)
    if config.dtw_denominator == "warping_path":
        for k, i in enumerate(targets):  # the warping path's length needs each table whole
            chain, v = [len(prefix) + k], candidates[i]
            while v != start:
                v = parent[v]
                chain.append(index[v])
            out[i] = warping_alignment_score(*dtw_with_steps(vectors[chain[::-1]], entities))
        return out
    costs = euclidean_costs(vectors, entities)
    rows: dict[str, tuple[np.ndarray, int]] = {}  # visited node -> (last DTW row, path length)
    for v in prefix:  # parents come before their children
        above = (None, 0) if v == start else rows[parent[v]]
        rows[v] = (dtw_next_row(above[0], costs[index[v]]), above[1] + 1)
    plus_one = config.dtw_denominator == "product_plus_one"
    for k, i in enumerate(targets):
        f = candidates[i]
        above = (None, 0) if f == start else rows[parent[f]]
        last = dtw_next_row(above[0], costs[len(prefix) + k])
        out[i] = alignment_score(float(last[-1]), above[1] + 1, len(entities), plus_one)
    return out


def _path_prefix(frontiers, start, parent, dist) -> list:
    """The visited nodes on the known shortest paths from ``start`` to ``frontiers``, nearest the start first (so
    parents come before their children)."""
    needed = set()
    for v in frontiers:
        while v != start and parent[v] not in needed:
            v = parent[v]
            needed.add(v)
    return sorted(needed, key=dist.__getitem__)
