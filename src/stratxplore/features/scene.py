"""Wiring per scan: annotations -> placed objects -> embedded names -> BEV builder."""

from collections.abc import Mapping

from ..data.objects import load_objects
from ..data.source import DataSource
from ..env.graph import NavGraph
from .bev import BEVBuilder, BEVConfig
from .embeddings import TextEmbedder
from .objects3d import ScanObjects, group_by_scan, place_objects


class SceneObjects:
    """Placed objects of every scan, computed on first use."""

    def __init__(self, source: DataSource, graphs: Mapping[str, NavGraph]):
        self.graphs = graphs
        self._by_scan = group_by_scan(load_objects(source))
        self._placed: dict[str, ScanObjects] = {}

    def __getitem__(self, scan: str) -> ScanObjects:
        if scan not in self._placed:
            self._placed[scan] = place_objects(self.graphs[scan], self._by_scan.get(scan, {}))
        return self._placed[scan]

    def bev_builder(self, scan: str, embedder: TextEmbedder, config: BEVConfig = BEVConfig()) -> BEVBuilder:
        placed = self[scan]
        return BEVBuilder(self.graphs[scan], placed, embedder.embed(list(placed.names)), config)
