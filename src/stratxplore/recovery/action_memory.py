"""Action memory: the directed graph of the viewpoints the agent has visited and the frontiers it has seen.

Each node has ``t_obs`` (the latest step at which it was observed: a visited node and the neighbours seen from it
share that step) and a flag, visited or frontier. Each edge u -> v holds the action score the planner gave v when
standing at u, normalised over u's candidates, and the edge's length. Edges between visited nodes are set to 0 (no
re-visits). A frontier's knowledge is the sum, over the visited nodes that saw it, of the direction pointing to it;
a visited node keeps its own knowledge vector.
"""

import heapq
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np


@dataclass
class MemoryNode:
    t_obs: int
    visited: bool
    order: int  # discovery order, the last tie-break of frontier selection
    knowledge: np.ndarray | None = None  # a visited node's own knowledge vector
    confidence: float = 0.0  # S_conf the planner gave it when it was last a candidate (at t_obs)
    seen_from: dict[str, np.ndarray] = field(default_factory=dict)  # observer -> direction knowledge (frontier)

    def frontier_knowledge(self, dim: int) -> np.ndarray:
        return sum(self.seen_from.values(), np.zeros(dim)) if self.seen_from else np.zeros(dim)


class ActionMemory:
    def __init__(self, dim: int = 0):
        self.dim = dim  # knowledge vector size (0: no knowledge kept)
        self.nodes: dict[str, MemoryNode] = {}
        self.scores: dict[str, dict[str, float]] = {}  # u -> {v: action score}
        self.lengths: dict[str, dict[str, float]] = {}  # undirected: u -> {v: metres}
        self.incoming: dict[str, float] = {}  # v -> sum of scores on edges into v: S_act

    def __len__(self) -> int:
        return len(self.nodes)

    def observe(self, t: int, node: str, candidates: Sequence[str], action_scores: Sequence[float],
                lengths: Sequence[float] | None = None, knowledge: np.ndarray | None = None,
                candidate_knowledge: np.ndarray | None = None, confidences: Sequence[float] | None = None) -> None:
        """The agent stands at ``node`` at step ``t`` and its planner scores ``candidates`` (``confidences``: its
        S_conf per candidate, kept for ``frontier_choice="confidence"``)."""
        me = self._node(node, t)
        me.t_obs, me.visited = t, True
        if knowledge is not None:
            me.knowledge = np.asarray(knowledge, dtype=float)
        me.seen_from.clear()
        scores = np.asarray(action_scores, dtype=float)
        if len(scores) != len(candidates):
            raise ValueError(f"{len(candidates)} candidates but {len(scores)} action scores")
        total = scores.sum()
        scores = scores / total if total > 0 else np.zeros(len(scores))
        for i, c in enumerate(candidates):
            cand = self._node(c, t)
            cand.t_obs = t
            if confidences is not None:
                cand.confidence = float(confidences[i])
            self._set_score(node, c, 0.0 if cand.visited else float(scores[i]))
            length = 1.0 if lengths is None else float(lengths[i])
            self.lengths.setdefault(node, {})[c] = self.lengths.setdefault(c, {})[node] = length
            if not cand.visited and candidate_knowledge is not None:
                cand.seen_from[node] = np.asarray(candidate_knowledge[i], dtype=float)
        # The node just became visited: its edges to and from other visited nodes go to 0.
        for u in list(self.lengths.get(node, ())):
            if self.nodes[u].visited:
                self._set_score(u, node, 0.0)
                self._set_score(node, u, 0.0)

    def frontiers(self) -> list[str]:
        return [v for v, n in self.nodes.items() if not n.visited]

    def visited(self) -> list[str]:
        return [v for v, n in self.nodes.items() if n.visited]

    def action_score(self, node: str) -> float:
        """S_act: the sum of the scores on the edges into ``node``."""
        return self.incoming.get(node, 0.0)

    def knowledge(self, node: str) -> np.ndarray:
        n = self.nodes[node]
        if n.visited:
            return n.knowledge if n.knowledge is not None else np.zeros(self.dim)
        return n.frontier_knowledge(self.dim)

    def shortest_paths(self, source: str) -> tuple[dict[str, float], dict[str, str]]:
        """Dijkstra over the known edges: (distance, predecessor) for every reachable node. Paths pass through
        visited nodes only, since only they have known edges."""
        dist, parent, heap = {source: 0.0}, {}, [(0.0, source)]
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            if not self.nodes[u].visited and u != source:
                continue  # a frontier's own edges are unknown
            for v, w in self.lengths.get(u, {}).items():
                nd = d + w
                if nd < dist.get(v, float("inf")):
                    dist[v], parent[v] = nd, u
                    heapq.heappush(heap, (nd, v))
        return dist, parent

    def path(self, source: str, target: str, parent: dict[str, str] | None = None) -> list[str]:
        """Nodes of the shortest known path source -> target, both included."""
        if parent is None:
            parent = self.shortest_paths(source)[1]
        if target != source and target not in parent:
            raise ValueError(f"{target} is not reachable from {source} in the action memory")
        out = [target]
        while out[-1] != source:
            out.append(parent[out[-1]])
        return out[::-1]

    def _node(self, v: str, t: int) -> MemoryNode:
        node = self.nodes.get(v)
        if node is None:
            node = self.nodes[v] = MemoryNode(t_obs=t, visited=False, order=len(self.nodes))
        return node

    def _set_score(self, u: str, v: str, score: float) -> None:
        edges = self.scores.setdefault(u, {})
        old = edges.get(v)
        if old is not None:
            self.incoming[v] -= old
        edges[v] = score
        self.incoming[v] = self.incoming.get(v, 0.0) + score
