"""What the neural agent knows in an episode (its topological map), and the tensors the planner reads.

``TopoMap`` grows by one observation per step: the current node becomes visited (with its pooled view feature and
the step), each candidate becomes a frontier if it is new (its feature: the mean of the views pointing to it from
the visited nodes that saw it), and the edges seen are kept with their lengths. ``collate`` turns a batch of maps
and observations into padded tensors (node 0 is the stop token, candidate slot 0 the local stop token).
"""

import math
from collections.abc import Mapping, Sequence

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from ..env.batch import Observation
from ..env.geometry import VIEW_ELEVATIONS, VIEW_HEADINGS, wrap_angle
from ..env.graph import NavGraph
from ..features.view_features import node_feature
from ..model.config import ModelConfig

STOP, VISITED, FRONTIER = 0, 1, 2  # node kinds; local kinds: stop 0, candidate 1, context 2


class TopoMap:
    def __init__(self, coverage: bool = True):
        """``coverage``: the views' last channel is object coverage (our features); else a user's (36, D) store."""
        self.coverage = coverage
        self.nodes: list[str] = []
        self.index: dict[str, int] = {}
        self.visited_at: dict[str, int] = {}
        self.feature: dict[str, np.ndarray] = {}  # visited: pooled view feature
        self.seen: dict[str, tuple[np.ndarray, int]] = {}  # frontier: (sum of view features toward it, count)
        self.position: dict[str, tuple[float, float, float]] = {}
        self.edges: list[tuple[int, int, float]] = []
        self._edge_set: set[tuple[int, int]] = set()
        self._paths: tuple[np.ndarray, np.ndarray] | None = None  # all-pairs (distances, predecessors), per update
        self._hops: np.ndarray | None = None  # all-pairs hop counts, per update
        self._csr: csr_matrix | None = None  # the known graph, per update

    def _add(self, v: str) -> int:
        if v not in self.index:
            self.index[v] = len(self.nodes)
            self.nodes.append(v)
        return self.index[v]

    def update(self, o: Observation, views: np.ndarray, position: tuple[float, float, float]) -> None:
        """Record the observation ``o``; ``views`` (36, F) are the current viewpoint's view features."""
        self._paths = self._hops = self._csr = None
        here = self._add(o.viewpoint)
        self.visited_at.setdefault(o.viewpoint, o.step)
        # The pooled object embedding, then the mean coverage: the same layout as a view feature.
        self.feature[o.viewpoint] = (np.append(node_feature(views), views[:, -1].mean()) if self.coverage
                                     else node_feature(views, has_coverage=False))
        self.position[o.viewpoint] = position
        self.seen.pop(o.viewpoint, None)
        for c in o.candidates:
            j = self._add(c.viewpoint_id)
            self.position.setdefault(c.viewpoint_id, c.point)
            if (here, j) not in self._edge_set:
                self._edge_set |= {(here, j), (j, here)}
                self.edges.append((here, j, c.rel_distance))
            if c.viewpoint_id not in self.visited_at:
                total, n = self.seen.get(c.viewpoint_id, (0.0, 0))
                self.seen[c.viewpoint_id] = (total + views[c.view_index], n + 1)

    def node_features(self, dim: int) -> np.ndarray:
        out = np.zeros((len(self.nodes), dim), np.float32)
        for i, v in enumerate(self.nodes):
            if v in self.feature:
                out[i] = self.feature[v]
            elif v in self.seen:
                total, n = self.seen[v]
                out[i] = total / n
        return out

    def _graph(self) -> csr_matrix:
        """The known graph, both directions of each edge (each kept once: ``_edge_set``), built once per update
        straight in CSR form: scipy's COO route cost four times as much, twice per step."""
        if self._csr is None:
            n = len(self.nodes)
            e = np.asarray(self.edges, float).reshape(-1, 3)
            a, b = e[:, 0].astype(np.int32), e[:, 1].astype(np.int32)
            rows, cols, w = np.concatenate([a, b]), np.concatenate([b, a]), np.concatenate([e[:, 2], e[:, 2]])
            order = np.lexsort((cols, rows))
            indptr = np.zeros(n + 1, np.int32)
            np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
            self._csr = csr_matrix((w[order], cols[order], indptr), shape=(n, n))
        return self._csr

    def shortest(self, source: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All-pairs known-graph distances (N, N), and the distances and predecessors from ``source``. Computed
        once per update: the batch tensors, the teacher and the route all read them."""
        if self._paths is None:
            self._paths = shortest_path(self._graph(), method="D", directed=True, return_predecessors=True)
        dist, pred = self._paths
        return dist, dist[source], pred[source]

    def hops(self, source: int) -> np.ndarray:
        """(N,) hop counts from ``source`` in the known graph (inf where unreachable); all pairs once per update."""
        if self._hops is None:
            self._hops = shortest_path(self._graph(), method="D", directed=True, unweighted=True)
        return self._hops[source]

    def action(self, source: str, k: int) -> list[str] | None:
        """The env action for the planner's node ``k`` (0 = stop, else map node ``k - 1``): its known route."""
        return None if k == 0 else self.route(source, self.nodes[k - 1])

    def route(self, source: str, target: str) -> list[str]:
        """The known shortest path source -> target, source excluded."""
        _, _, pred = self.shortest(self.index[source])
        out, j = [], self.index[target]
        while j != self.index[source]:
            out.append(self.nodes[j])
            j = int(pred[j])
            if j < 0:
                raise ValueError(f"{target} is not reachable from {source} in the agent's map")
        return out[::-1]


def collate(maps: Sequence[TopoMap], observations: Sequence[Observation], view_feats: Sequence[np.ndarray],
            text_ids: Sequence[Sequence[int]], config: ModelConfig, graphs: Mapping[str, NavGraph],
            local_context: Sequence[tuple[np.ndarray, np.ndarray]] | None = None) -> dict:
    """Padded planner inputs for one step of a batch (maps already updated with ``observations``).

    ``local_context``: per agent (features (K, F), 4-d positions (K, 4)) to use instead of the 36 views (the BEV
    cells); by default the views and their angles relative to the agent. With ``config.geometry`` the positions
    get four more columns (zero for context tokens) and candidates their distance, height change and degree.
    Filled as numpy arrays, then wrapped: writing tensors element by element costs microseconds a write.
    """
    feature_dim, geometry = config.feature_dim, config.geometry
    b = len(maps)
    n_max = 1 + max(len(m.nodes) for m in maps)
    c_max = max(1, max(len(o.candidates) for o in observations))
    ctx = [(v, _view_angles(o)) for v, o in zip(view_feats, observations)] if local_context is None else local_context
    t_max = 1 + c_max + max(len(f) for f, _ in ctx)
    l_max = max(len(ids) for ids in text_ids)
    f32, i64 = np.float32, np.int64
    out = {
        "text_ids": np.zeros((b, l_max), i64), "text_mask": np.zeros((b, l_max), bool),
        "node_feats": np.zeros((b, n_max, feature_dim), f32), "node_pose": np.zeros((b, n_max, config.pose_dim), f32),
        "node_step": np.zeros((b, n_max), i64), "node_kind": np.zeros((b, n_max), i64),
        "node_mask": np.zeros((b, n_max), bool), "node_dist": np.zeros((b, n_max, n_max), f32),
        "node_allowed": np.zeros((b, n_max), bool), "first_hop": np.zeros((b, n_max), i64),
        "local_feats": np.zeros((b, t_max, feature_dim), f32),
        "local_angle": np.zeros((b, t_max, config.angle_dim), f32),
        "local_step": np.array([o.step for o in observations], i64),
        "local_kind": np.zeros((b, t_max), i64), "local_mask": np.zeros((b, t_max), bool),
        "cand_token": np.zeros((b, c_max), i64), "cand_mask": np.zeros((b, c_max), bool),
        "cand_node": np.zeros((b, c_max), i64),
    }
    for i, (m, o, views, ids) in enumerate(zip(maps, observations, view_feats, text_ids)):
        out["text_ids"][i, :len(ids)] = ids
        out["text_mask"][i, :len(ids)] = True
        n = len(m.nodes)
        here = m.index[o.viewpoint]
        all_dist, _, pred = m.shortest(here)
        out["node_feats"][i, 1:n + 1] = m.node_features(feature_dim)
        pose = _poses(m, o)
        if geometry:  # DUET's pose terms: known-route distance and hops from the agent, and where it stands
            pose = np.concatenate([pose, np.stack([np.minimum(all_dist[here], 100.0) / 10,
                                                   np.minimum(m.hops(here), 20.0) / 10,
                                                   (np.arange(n) == here).astype(float)], 1)], 1)
        out["node_pose"][i, 1:n + 1] = pose
        visited_at = np.array([m.visited_at.get(v, -1) for v in m.nodes])
        visited = visited_at >= 0
        out["node_step"][i, 1:n + 1] = visited_at + 1
        out["node_kind"][i, 1:n + 1] = np.where(visited, VISITED, FRONTIER)
        # Only nodes the agent can walk to: after a relocation (a kidnapping) the part of the map it came from may
        # be cut off.
        reachable = np.isfinite(all_dist[here])
        out["node_allowed"][i, 1:n + 1] = (~visited | (config.revisit & (np.arange(n) != here))) & reachable
        out["node_mask"][i, :n + 1] = True
        out["node_allowed"][i, 0] = True
        out["node_dist"][i, 1:n + 1, 1:n + 1] = np.where(np.isfinite(all_dist), all_dist, 100.0)
        # Candidate slots, and each node's first hop on its known route from here.
        nc = len(o.candidates)
        cand = np.array([m.index[c.viewpoint_id] for c in o.candidates], i64)
        out["cand_node"][i, :nc] = cand + 1
        out["cand_token"][i, :nc] = np.arange(1, nc + 1)
        out["cand_mask"][i, :nc] = True
        slot = np.zeros(n, i64)
        slot[cand] = np.arange(1, nc + 1)
        hop = first_hops(pred, here)
        out["first_hop"][i, 1:n + 1] = np.where(hop >= 0, slot[np.maximum(hop, 0)], 0)
        # Local tokens: stop, candidates, context.
        feats, pos = ctx[i]
        out["local_kind"][i, 1:1 + nc] = 1
        out["local_kind"][i, 1 + nc:1 + nc + len(feats)] = 2
        if nc:
            out["local_feats"][i, 1:1 + nc] = views[[c.view_index for c in o.candidates]]
            out["local_angle"][i, 1:1 + nc] = _candidate_angles(o, graphs[o.scan], geometry)
        out["local_feats"][i, 1 + nc:1 + nc + len(feats)] = feats
        out["local_angle"][i, 1 + nc:1 + nc + len(feats), :4] = pos
        out["local_mask"][i, :1 + nc + len(feats)] = True
    return {k: torch.from_numpy(v) for k, v in out.items()}


def first_hops(pred: np.ndarray, source: int) -> np.ndarray:
    """(N,) the first node after ``source`` on the known route to each node, from the shortest-path predecessors
    ``pred`` (N,) of ``source``: ``source`` for itself, negative where unreachable."""
    hop = np.arange(len(pred))
    for _ in range(len(pred)):
        up = pred[np.maximum(hop, 0)]
        walk = (hop >= 0) & (hop != source) & (up != source)
        if not walk.any():
            break
        hop = np.where(walk, up, hop)
    return hop


def _candidate_angles(o: Observation, graph: NavGraph, geometry: bool) -> np.ndarray:
    """(C, 4) [cos h, sin h, cos e, sin e] of each candidate relative to the agent; with ``geometry`` (C, 8): then
    its distance / 5 m, the height change to it / 3 m (stairs), its number of neighbours / 5 (junctions), and 1."""
    here_z = graph.points[o.node][2]
    rows = []
    for c in o.candidates:
        row = [math.cos(c.rel_heading), math.sin(c.rel_heading), math.cos(c.rel_elevation), math.sin(c.rel_elevation)]
        if geometry:
            row += [c.rel_distance / 5, (c.point[2] - here_z) / 3, len(graph.adjacent[c.ix]) / 5, 1.0]
        rows.append(row)
    return np.asarray(rows, np.float32)


def _view_angles(o: Observation) -> np.ndarray:
    h = wrap_angle(VIEW_HEADINGS - o.heading)
    e = VIEW_ELEVATIONS - o.elevation
    return np.stack([np.cos(h), np.sin(h), np.cos(e), np.sin(e)], 1).astype(np.float32)


def _poses(m: TopoMap, o: Observation) -> np.ndarray:
    """(N, 5) [cos h, sin h, cos e, sin e, distance / 10] of every node relative to the agent's pose."""
    here = np.asarray(m.position[o.viewpoint])
    pts = np.array([m.position[v] for v in m.nodes]) - here
    horiz = np.hypot(pts[:, 0], pts[:, 1])
    h = wrap_angle(np.arctan2(pts[:, 0], pts[:, 1]) - o.heading)
    e = np.arctan2(pts[:, 2], horiz) - o.elevation
    return np.stack([np.cos(h), np.sin(h), np.cos(e), np.sin(e), np.linalg.norm(pts, axis=1) / 10], 1)
