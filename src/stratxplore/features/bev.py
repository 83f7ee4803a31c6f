"""The ego-centric grid around the agent (BEV local-map input): 21 x 21 cells of 0.5 m, rotated to its heading.

Row 0 is the farthest ahead, column 0 the farthest left; the agent stands in the centre cell. Per cell: the mean
embedding of the placed objects that fall in it, their count, a navigability channel (how many of the agent's
navigable neighbours fall in it) and its polar position (distance / radius, bearing / pi, clockwise positive).
Objects count when they lie between ``floor_band`` metres above the agent's floor, so other storeys stay out.
"""

from dataclasses import dataclass

import numpy as np

from ..env.graph import NavGraph
from .objects3d import ScanObjects


@dataclass(frozen=True)
class BEVConfig:
    size: int = 21  # cells per side (odd, so the agent has a centre cell)
    cell: float = 0.5  # metres
    floor_band: tuple[float, float] = (-0.5, 2.5)  # object height above the agent's floor, metres


@dataclass(frozen=True)
class BEVInput:
    features: np.ndarray  # (S, S, D) mean object embedding per cell (0 where empty)
    counts: np.ndarray  # (S, S) objects per cell
    navigable: np.ndarray  # (S, S) navigable neighbours per cell
    polar: np.ndarray  # (S, S, 2) (distance / radius, bearing / pi) of the cell centre
    candidate_cells: dict[int, int]  # neighbour node -> flat cell index (row * S + col), -1 outside the grid


def polar_grid(config: BEVConfig) -> np.ndarray:
    s, half = config.size, config.size // 2
    fwd = (half - np.arange(s))[:, None] * config.cell * np.ones((1, s))
    right = (np.arange(s) - half)[None, :] * config.cell * np.ones((s, 1))
    radius = half * config.cell
    return np.stack([np.hypot(right, fwd) / radius, np.arctan2(right, fwd) / np.pi], -1).astype(np.float32)


class BEVBuilder:
    """Per scan: placed objects and their embeddings; per step: ``build(node, heading)``."""

    def __init__(self, graph: NavGraph, objects: ScanObjects, vectors: np.ndarray, config: BEVConfig = BEVConfig()):
        if len(objects.ids) != len(vectors):
            raise ValueError(f"scan {graph.scan}: {len(objects.ids)} objects but {len(vectors)} embedding rows")
        self.graph, self.objects, self.vectors, self.config = graph, objects, vectors.astype(np.float32), config
        self._polar = polar_grid(config)

    def cells(self, node: int, heading: float, points: np.ndarray) -> np.ndarray:
        """Flat cell index of each point (-1 outside the grid), for an agent at ``node`` facing ``heading``."""
        cfg, half = self.config, self.config.size // 2
        off = points[:, :2] - self.graph.positions[node, :2]
        sin, cos = np.sin(heading), np.cos(heading)
        right = off[:, 0] * cos - off[:, 1] * sin
        fwd = off[:, 0] * sin + off[:, 1] * cos
        col = np.floor(right / cfg.cell + 0.5).astype(int) + half
        row = half - np.floor(fwd / cfg.cell + 0.5).astype(int)
        inside = (col >= 0) & (col < cfg.size) & (row >= 0) & (row < cfg.size)
        return np.where(inside, row * cfg.size + col, -1)

    def build(self, node: int, heading: float) -> BEVInput:
        s, dim = self.config.size, self.vectors.shape[1]
        floor = self.graph.positions[node, 2] - self.graph.heights[node]
        rel_z = self.objects.positions[:, 2] - floor
        in_band = (rel_z >= self.config.floor_band[0]) & (rel_z <= self.config.floor_band[1])
        cell = self.cells(node, heading, self.objects.positions)
        keep = in_band & (cell >= 0)
        counts = np.bincount(cell[keep], minlength=s * s).astype(np.float32)
        feats = np.zeros((s * s, dim), np.float32)
        np.add.at(feats, cell[keep], self.vectors[keep])
        occupied = counts > 0
        feats[occupied] /= counts[occupied, None]
        nbrs = self.graph.neighbours[node]
        nbr_cells = self.cells(node, heading, self.graph.positions[nbrs])
        navigable = np.bincount(nbr_cells[nbr_cells >= 0], minlength=s * s).astype(np.float32)
        return BEVInput(feats.reshape(s, s, dim), counts.reshape(s, s), navigable.reshape(s, s), self._polar,
                        {int(j): int(c) for j, c in zip(nbrs, nbr_cells)})
