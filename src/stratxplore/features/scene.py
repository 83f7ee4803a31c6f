"""Wiring per scan: annotations -> placed objects -> embedded names -> BEV builder."""

from collections.abc import Mapping

import numpy as np

from ..data.objects import load_objects
from ..data.source import DataSource
from ..env.graph import NavGraph
from .bev import BEVBuilder, BEVConfig
from .embeddings import TextEmbedder
from .objects3d import ScanObjects, group_by_scan, place_objects


class SceneObjects:
    """Placed objects of every scan, computed on first use."""

    def __init__(self, source: DataSource, graphs: Mapping[str, NavGraph], objects: Mapping | None = None):
        """``objects``: the annotations, when the caller has them loaded already."""
        self.graphs = graphs
        self._by_scan = group_by_scan(load_objects(source) if objects is None else objects)
        self._placed: dict[str, ScanObjects] = {}

    def listed(self, scan: str) -> dict:
        """``{viewpoint: [objects]}``: the annotations of one scan's viewpoints."""
        return self._by_scan.get(scan, {})

    def __getitem__(self, scan: str) -> ScanObjects:
        if scan not in self._placed:
            self._placed[scan] = place_objects(self.graphs[scan], self.listed(scan))
        return self._placed[scan]

    def bev_builder(self, scan: str, embedder: TextEmbedder, config: BEVConfig = BEVConfig()) -> BEVBuilder:
        placed = self[scan]
        return BEVBuilder(self.graphs[scan], placed, embedder.embed(list(placed.names)), config)


class BEVContext:
    """The ego-centric grid as local-branch tokens: ``(scan, node, heading) -> (features (441, D + 1),
    positions (441, 4))``, features the cell's mean object embedding and its object count / 5, positions
    (distance / radius, bearing / pi, navigable neighbours, 1)."""

    def __init__(self, scenes: SceneObjects, embedder: TextEmbedder, config: BEVConfig = BEVConfig()):
        self.scenes, self.embedder, self.config = scenes, embedder, config
        self._builders: dict[str, BEVBuilder] = {}

    def __call__(self, scan: str, node: int, heading: float) -> tuple[np.ndarray, np.ndarray]:
        if scan not in self._builders:
            self._builders[scan] = self.scenes.bev_builder(scan, self.embedder, self.config)
        x = self._builders[scan].build(node, heading)
        cells = self.config.size ** 2
        feats = np.concatenate([x.features.reshape(cells, -1), x.counts.reshape(cells, 1) / 5], 1)
        pos = np.concatenate([x.polar.reshape(cells, 2), x.navigable.reshape(cells, 1), np.ones((cells, 1))], 1)
        return feats.astype(np.float32), pos.astype(np.float32)
