"""The teacher and the labels of imitation learning, at any state a rollout reaches.

Teacher, from any node: at the goal, stop; elsewhere the node v of the agent's map on the best route to the goal,
the one minimising (known-route length from the agent to v) + (geodesic distance from v to the goal) among the nodes
the planner may choose: the frontiers, and the visited nodes when ``model.revisit`` (so a goal already passed is
walked back to, then stopped at).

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


def teacher_targets(policy: NeuralPolicy, observations: Sequence[Observation], batch: dict,
                    graphs: Mapping[str, NavGraph]) -> torch.Tensor:
    """(B,) index into the map's nodes (0 = stop) of the teacher's action for each observation."""
    targets = torch.zeros(len(observations), dtype=torch.long)
    allowed_all = batch["node_allowed"].cpu().numpy()
    for i, o in enumerate(observations):
        graph = graphs[o.scan]
        goal = graph.node(o.episode.goal)
        if o.node == goal:
            continue
        m = policy.maps[o.instr_id]
        _, dist_here, _ = m.shortest(m.index[o.viewpoint])
        allowed = allowed_all[i, 1:len(m.nodes) + 1]
        to_goal = graph.distances[[graph.index[v] for v in m.nodes], goal]
        cost = np.where(allowed, dist_here + to_goal, np.inf)
        targets[i] = int(np.argmin(cost)) + 1
    return targets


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


class Labeller:
    """The labels of a rollout's states: called with a step's active observations, it updates the maps and returns
    the planner's inputs, the teacher's actions and the confidence targets (``variant``) there."""

    def __init__(self, policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                 variant: str, d_max: float):
        self.policy, self.graphs, self.variant, self.d_max = policy, graphs, variant, d_max
        self.refs = {ep.instr_id: [graphs[ep.scan].node(v) for v in ep.path] for ep in episodes}
        self.visited: dict[str, set[int]] = {ep.instr_id: set() for ep in episodes}

    def __call__(self, active: Sequence[Observation]) -> tuple[dict, torch.Tensor, torch.Tensor]:
        for o in active:
            self.visited[o.instr_id].add(o.node)
        batch = self.policy.inputs(active)
        target = teacher_targets(self.policy, active, batch, self.graphs)
        conf = confidence_labels(active, self.graphs, self.refs, self.visited, batch["cand_mask"].shape[1],
                                 self.variant, self.d_max)
        return batch, target, conf
