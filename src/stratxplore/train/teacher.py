"""The teachers and the labels of imitation learning, at any state a rollout reaches.

Both teachers pick a node v among those the planner may choose (the frontiers, and the visited nodes when
``model.revisit``, so a goal already passed is walked back to, then stopped at):

- ``shortest`` (R2R's, DESIGN section 8): at the goal, stop; elsewhere the v on the best route to the goal,
  minimising (known-route length from the agent to v) + (geodesic distance from v to the goal).
- ``ndtw`` (for R4R, whose paths are not shortest paths and which is scored on following them): while the walk so
  far is the reference's beginning, the reference's next node (the walk whose nDTW is 1: DUET's teacher-forced
  walk); off it, at the goal, stop; elsewhere DUET's ``--expert_policy ndtw``, the v maximising the nDTW against the
  reference of the walk so far followed by the known route to v (ties to the shortest teacher's cost). Greedy as
  DUET's is, off the reference next to the goal it may take the goal over walking back to the path.

Confidence labels, per candidate: the targets of ``recovery.targets`` for the variant the run trains
(``TrainConfig.confidence_target``), measured against the reference path (or the part of it not yet passed).
"""

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from ..agents.neural import NeuralPolicy
from ..data.r2r import Episode
from ..env.batch import Observation
from ..env.graph import NavGraph
from ..recovery.targets import confidence_targets, progress_targets, remaining_reference, remaining_targets

TEACHERS = ("shortest", "ndtw")


def teacher_targets(policy: NeuralPolicy, observations: Sequence[Observation], batch: dict,
                    graphs: Mapping[str, NavGraph], walks: "Walks | None" = None) -> torch.Tensor:
    """(B,) index into the map's nodes (0 = stop) of the teacher's action for each observation: the shortest
    teacher's, or with ``walks`` (each agent's walk so far) the nDTW teacher's."""
    targets = torch.zeros(len(observations), dtype=torch.long)
    allowed_all = batch["node_allowed"].cpu().numpy()
    for i, o in enumerate(observations):
        graph = graphs[o.scan]
        goal = graph.node(o.episode.goal)
        m = policy.maps[o.instr_id]
        allowed = allowed_all[i, 1:len(m.nodes) + 1]
        following = walks.next_on_reference(o.instr_id) if walks is not None else None
        if following is not None and allowed[m.index[graph.ids[following]]]:
            # On the reference so far: its next node, the walk whose nDTW is 1 (DUET's teacher-forced walk).
            targets[i] = m.index[graph.ids[following]] + 1
            continue
        if o.node == goal:
            continue
        here = m.index[o.viewpoint]
        _, dist_here, pred = m.shortest(here)
        nodes = np.asarray([graph.index[v] for v in m.nodes])
        cost = np.where(allowed, dist_here + graph.distances[nodes, goal], np.inf)
        if walks is None:
            targets[i] = int(np.argmin(cost)) + 1
            continue
        ref = walks.refs[o.instr_id]
        dtw = route_dtw(walks.rows[o.instr_id], graph.distances[np.ix_(nodes, ref)], here, dist_here, pred)
        dtw = np.where(np.isfinite(cost), np.round(dtw, 9), np.inf)  # rounded: equal alignments tie exactly
        targets[i] = int(np.lexsort((cost, dtw))[0]) + 1
    return targets


def extend_dtw(row: np.ndarray, cost: np.ndarray) -> np.ndarray:
    """The DTW row (R + 1,) of a walk against a reference of R nodes after one more node, whose distances to the
    reference's nodes are ``cost`` (R,). ``row[j]``: the cost of aligning the walk with the first j reference
    nodes; the walk's nDTW is ``exp(-row[R] / (R * threshold))``. The recurrence row[j] = cost[j] +
    min(prev[j - 1], prev[j], row[j - 1]) unrolls to a running minimum, so the row is a few vector operations."""
    before = np.minimum(row[:-1], row[1:])  # min(prev[j - 1], prev[j]) for j = 1..R
    total = np.cumsum(cost)
    out = np.empty_like(row)
    out[0] = np.inf
    out[1:] = total + np.minimum.accumulate(before - (total - cost))
    return out


def walk_dtw(walk: Sequence[int], ref: Sequence[int], distances: np.ndarray) -> np.ndarray:
    """The DTW row of ``walk`` (graph nodes) against ``ref``."""
    row = np.full(len(ref) + 1, np.inf)
    row[0] = 0.0
    for node in walk:
        row = extend_dtw(row, distances[node, ref])
    return row


def route_dtw(row: np.ndarray, costs: np.ndarray, source: int, dist: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """(N,) the final DTW cost of the walk so far (its row ``row``, ending at map node ``source``) extended by the
    known route to each map node; ``costs`` (N, R): each map node's distances to the reference nodes; ``dist`` and
    ``pred``: the known graph's distances and predecessors from ``source`` (inf where unreachable). Each node's row
    is its predecessor's extended by it, so every node is visited once, nearest first."""
    rows = {source: row}
    out = np.full(len(dist), np.inf)
    out[source] = row[-1]
    for j in np.argsort(dist, kind="stable"):
        if j != source and np.isfinite(dist[j]):
            rows[j] = extend_dtw(rows[int(pred[j])], costs[j])
            out[j] = rows[j][-1]
    return out


def confidence_labels(observations: Sequence[Observation], graphs: Mapping[str, NavGraph], refs: dict,
                      visited: dict, width: int, variant: str, d_max: float) -> torch.Tensor:
    """(B, width) confidence target per candidate slot (zero past the candidates)."""
    out = torch.zeros(len(observations), width)
    for i, o in enumerate(observations):
        if not o.candidates:
            continue
        d = graphs[o.scan].distances
        cands = [c.ix for c in o.candidates]
        ref = refs[o.instr_id]
        if variant in ("paper", "softmax"):
            variant_name = "softmax" if variant == "softmax" else "one_minus_distance"
            y = confidence_targets(d[cands][:, ref].min(axis=1), d_max, variant_name)
        else:  # both measure each candidate against the part of the reference not yet passed
            to_remaining = d[cands][:, remaining_reference(ref, visited[o.instr_id])].min(axis=1)
            goal = ref[-1]
            y = (remaining_targets(to_remaining, d_max) if variant == "remaining"
                 else progress_targets(d[o.node, cands], d[cands, goal], d[o.node, goal], to_remaining))
        out[i, :len(cands)] = torch.from_numpy(np.asarray(y, np.float32))
    return out


class Walks:
    """Each agent's walk so far (graph nodes) and its DTW row against its reference: the nDTW teacher's state."""

    def __init__(self, refs: Mapping[str, list[int]], graphs: Mapping[str, NavGraph]):
        self.refs, self.graphs = refs, graphs
        self.walks: dict[str, list[int]] = {}
        self.rows: dict[str, np.ndarray] = {}

    def extend(self, instr_id: str, scan: str, nodes: Sequence[int]) -> None:
        distances, ref = self.graphs[scan].distances, self.refs[instr_id]
        walk = self.walks.setdefault(instr_id, [])
        row = self.rows[instr_id] if instr_id in self.rows else walk_dtw([], ref, distances)
        for node in nodes:
            walk.append(node)
            row = extend_dtw(row, distances[node, ref])
        self.rows[instr_id] = row

    def next_on_reference(self, instr_id: str) -> int | None:
        """The reference's next node while the walk is the reference's beginning, else None."""
        walk, ref = self.walks[instr_id], self.refs[instr_id]
        return ref[len(walk)] if len(walk) < len(ref) and walk == ref[:len(walk)] else None


class Labeller:
    """The labels of a rollout's states: called with a step's active observations, it updates the maps and returns
    the planner's inputs, the ``teacher``'s actions and the confidence targets (``variant``) there."""

    def __init__(self, policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                 variant: str, d_max: float, teacher: str = "shortest"):
        if teacher not in TEACHERS:
            raise ValueError(f"unknown teacher {teacher!r} (known: {', '.join(TEACHERS)})")
        self.policy, self.graphs, self.variant, self.d_max = policy, graphs, variant, d_max
        self.refs = {ep.instr_id: [graphs[ep.scan].node(v) for v in ep.path] for ep in episodes}
        self.visited: dict[str, set[int]] = {ep.instr_id: set() for ep in episodes}
        self.walks = Walks(self.refs, graphs) if teacher == "ndtw" else None
        self.last: dict[str, str] = {}  # where each agent was last labelled

    def __call__(self, active: Sequence[Observation]) -> tuple[dict, torch.Tensor, torch.Tensor]:
        for o in active:
            self.visited[o.instr_id].add(o.node)
        if self.walks is not None:
            self._walk(active)
        batch = self.policy.inputs(active)
        target = teacher_targets(self.policy, active, batch, self.graphs, self.walks)
        conf = confidence_labels(active, self.graphs, self.refs, self.visited, batch["cand_mask"].shape[1],
                                 self.variant, self.d_max)
        return batch, target, conf

    def _walk(self, active: Sequence[Observation]) -> None:
        """Extend each walk by the route taken since the last label: the known route on the agent's map as it was
        when the action was chosen (the maps are updated after this)."""
        for o in active:
            last = self.last.get(o.instr_id)
            if last is None:
                self.walks.extend(o.instr_id, o.scan, [o.node])
            elif last != o.viewpoint:
                index = self.graphs[o.scan].index
                route = self.policy.maps[o.instr_id].route(last, o.viewpoint)
                self.walks.extend(o.instr_id, o.scan, [index[v] for v in route])
            self.last[o.instr_id] = o.viewpoint
