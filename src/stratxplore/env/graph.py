"""Navigation graphs: one node per included viewpoint, an edge per navigable pair, weighted by 3-D distance.

All-pairs geodesic distances and shortest-path predecessors come from scipy's csgraph (Dijkstra in C), built
once per scan and cached in memory and on disk (``$STRATXPLORE_CACHE``, default ``~/.cache/stratxplore``).
"""

import hashlib
import os
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import NamedTuple

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from ..data.connectivity import Connectivity, connectivity_file, load_connectivity
from ..data.errors import DataError, NotFound
from ..data.io import atomic_write
from ..data.source import DataSource
from .geometry import closest_view

CACHE_ENV = "STRATXPLORE_CACHE"
_CACHE_VERSION = "graph-v1"


class Hop(NamedTuple):
    """A move from a node to one of its neighbours."""

    target: int  # node index
    heading: float  # world-frame heading toward the target, radians in [-pi, pi]
    elevation: float  # world-frame elevation toward the target
    distance: float  # metres
    view: int  # the view (0..35) whose centre is closest to the target's direction


@dataclass(frozen=True, eq=False)
class NavGraph:
    scan: str
    ids: tuple[str, ...]
    positions: np.ndarray  # (N, 3) camera positions, metres
    heights: np.ndarray  # (N,) camera height above the floor
    navigable: np.ndarray  # (N, N) bool, the simulator's `unobstructed` among included viewpoints
    distances: np.ndarray  # (N, N) float64 geodesic distances (inf when unreachable)
    predecessors: np.ndarray  # (N, N) int32: predecessors[i, j] = node before j on the path i -> j, -9999 if none
    index: dict[str, int] = field(init=False, repr=False)
    neighbours: tuple[np.ndarray, ...] = field(init=False, repr=False)  # neighbours[i]: sorted node indices

    def __post_init__(self):
        object.__setattr__(self, "index", {v: i for i, v in enumerate(self.ids)})
        rows, cols = np.nonzero(self.navigable)  # row-major: each node's neighbours are one sorted run
        runs = np.split(cols, np.searchsorted(rows, np.arange(1, len(self.ids))))
        object.__setattr__(self, "neighbours", tuple(runs))

    def __len__(self) -> int:
        return len(self.ids)

    def __contains__(self, viewpoint: str) -> bool:
        return viewpoint in self.index

    def node(self, viewpoint: str) -> int:
        try:
            return self.index[viewpoint]
        except KeyError:
            raise NotFound(f"scan {self.scan}", f"viewpoint {viewpoint!r}", "not an included viewpoint") from None

    @cached_property
    def adjacent(self) -> tuple[frozenset[int], ...]:
        """adjacent[i]: the set of i's neighbours, for O(1) membership tests in Python loops."""
        return tuple(frozenset(nbrs.tolist()) for nbrs in self.neighbours)

    @cached_property
    def points(self) -> tuple[tuple[float, float, float], ...]:
        return tuple(map(tuple, self.positions.tolist()))

    @cached_property
    def hops(self) -> tuple[tuple[Hop, ...], ...]:
        """hops[i]: the moves out of node i with their world-frame direction, in node order."""
        out = []
        for i, nbrs in enumerate(self.neighbours):
            offsets = self.positions[nbrs] - self.positions[i]
            headings = np.arctan2(offsets[:, 0], offsets[:, 1])
            elevations = np.arctan2(offsets[:, 2], np.hypot(offsets[:, 0], offsets[:, 1]))
            views = closest_view(headings, elevations)
            out.append(tuple(
                Hop(int(j), float(h), float(e), float(d), int(v))
                for j, h, e, d, v in zip(nbrs, headings, elevations, np.linalg.norm(offsets, axis=1), views)
            ))
        return tuple(out)

    def distance(self, a: str, b: str) -> float:
        return float(self.distances[self.node(a), self.node(b)])

    def path_nodes(self, i: int, j: int) -> list[int]:
        """Node indices of the shortest path i -> j, both ends included."""
        if i != j and self.predecessors[i, j] < 0:
            raise ValueError(f"scan {self.scan}: {self.ids[j]} is unreachable from {self.ids[i]}")
        out = [j]
        while j != i:
            j = int(self.predecessors[i, j])
            out.append(j)
        return out[::-1]

    def path(self, a: str, b: str) -> list[str]:
        """Viewpoint ids of the shortest path a -> b, both ends included."""
        return [self.ids[k] for k in self.path_nodes(self.node(a), self.node(b))]

    @classmethod
    def from_connectivity(cls, conn: Connectivity) -> "NavGraph":
        rows, cols = np.nonzero(conn.navigable)
        weights = np.linalg.norm(conn.positions[rows] - conn.positions[cols], axis=1)
        n = len(conn.ids)
        adj = csr_matrix((weights, (rows, cols)), shape=(n, n))
        # Floyd-Warshall beats Dijkstra from every node on graphs this small (Matterport scans have at most 349
        # nodes: 1.5x faster, same predecessors); Dijkstra scales better past a few hundred nodes.
        method = "FW" if n <= 500 else "D"
        dist, pred = shortest_path(adj, method=method, directed=True, return_predecessors=True)
        return cls(conn.scan, conn.ids, conn.positions, conn.heights, conn.navigable, dist, pred.astype(np.int32))


class GraphStore(Mapping[str, NavGraph]):
    """All scans' graphs of one data source, loaded on first use: ``graphs[scan]``."""

    def __init__(self, source: DataSource, cache_dir: str | os.PathLike | None = None, disk_cache: bool = True):
        self.source = source
        self.disk_cache = disk_cache
        self.cache_dir = Path(cache_dir or os.environ.get(CACHE_ENV) or Path.home() / ".cache" / "stratxplore")
        self._graphs: dict[str, NavGraph] = {}
        self._scans = source.scans()

    def __getitem__(self, scan: str) -> NavGraph:
        graph = self._graphs.get(scan)
        if graph is None:
            graph = self._graphs[scan] = self._load(scan)
        return graph

    def __iter__(self) -> Iterator[str]:
        return iter(self._scans)

    def __len__(self) -> int:
        return len(self._scans)

    def __contains__(self, scan) -> bool:
        return scan in self._scans or self.source.exists(connectivity_file(scan))

    def _load(self, scan: str) -> NavGraph:
        if not self.disk_cache:
            return NavGraph.from_connectivity(load_connectivity(self.source, scan))
        cached = self.cache_dir / "graphs" / f"{scan}-{self._fingerprint(scan)}.npz"
        if cached.is_file():
            try:
                with np.load(cached, allow_pickle=False) as z:
                    return NavGraph(scan, tuple(z["ids"].tolist()), z["positions"], z["heights"], z["navigable"],
                                    z["distances"], z["predecessors"])
            except (OSError, KeyError, ValueError):
                pass  # a damaged cache entry is rebuilt below
        graph = NavGraph.from_connectivity(load_connectivity(self.source, scan))
        arrays = dict(ids=np.array(graph.ids), positions=graph.positions, heights=graph.heights,
                      navigable=graph.navigable, distances=graph.distances, predecessors=graph.predecessors)
        atomic_write(cached, lambda f: np.savez(f, **arrays), binary=True)
        return graph

    def _fingerprint(self, scan: str) -> str:
        try:
            path = self.source.path(connectivity_file(scan))
        except DataError:
            where = str(self.source.root / connectivity_file(scan))
            raise DataError(where, None, f"no connectivity for scan {scan!r}") from None
        st = path.stat()
        key = f"{_CACHE_VERSION}|{path}|{st.st_size}|{st.st_mtime_ns}"
        return hashlib.sha256(key.encode()).hexdigest()[:16]

