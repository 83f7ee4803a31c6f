"""Objects in sight beyond the annotations' reach (``view_objects: sighted``).

REVERIE lists an object at a viewpoint only when it lies within about 3 m of it, so most views toward an R2R
episode's first move are empty although a camera there would see the room beyond. This adds, for a viewpoint v,
every placed object within ``max_distance`` of v's camera that is listed at a viewpoint in sight of v (the
simulator's ``visible``), as the box it would make in each of v's views that holds its centre: its size is the
median metric size of its annotated boxes (pixels times depth over the focal length), divided by its depth from v.
With these the view toward the first move holds an object in 85% of val_unseen episodes, against 30%
(``pytest tests/test_sightlines.py -s`` prints both, and how far the listed objects lie).

It is an approximation of what pixels would show: an object listed at a viewpoint in sight may itself be hidden
(behind a door frame, round a corner), and one listed nowhere in sight is never added.
"""

from collections import defaultdict
from collections.abc import Mapping, Sequence
from functools import lru_cache

import numpy as np

from ..data.connectivity import load_connectivity
from ..data.objects import IMAGE_HEIGHT, IMAGE_WIDTH, AnnotatedObject
from ..data.source import DataSource
from ..env.graph import NavGraph
from .objects3d import CX, CY, FOCAL, ScanObjects, view_axes, view_pixels
from .scene import SceneObjects
from .view_features import view_features

MAX_DISTANCE = 8.0  # metres from the camera: a large room's length


def metric_sizes(graph: NavGraph, placed: ScanObjects, listed: Mapping[str, Sequence[AnnotatedObject]]) -> np.ndarray:
    """(M, 2) width and height in metres of each placed object: the median over the viewpoints listing it of its
    most central box's pixel size times its depth in that view over the focal length; NaN if never in front."""
    where = {oid: i for i, oid in enumerate(placed.ids)}
    found = defaultdict(list)
    for vp, objs in listed.items():
        if vp not in graph.index:
            continue
        camera = graph.positions[graph.index[vp]]
        for o in objs:
            j = where.get(o.object_id)
            if j is None:
                continue
            cx, cy = o.boxes[:, 0] + o.boxes[:, 2] / 2, o.boxes[:, 1] + o.boxes[:, 3] / 2
            k = int(np.argmin((cx - CX) ** 2 + (cy - CY) ** 2))  # a box cut by the border is too small
            depth = float((placed.positions[j] - camera) @ view_axes(o.views[k:k + 1])[0][0])
            if depth > 0:
                found[j].append(o.boxes[k, 2:] * depth / FOCAL)
    sizes = np.full((len(placed.ids), 2), np.nan)
    for j, s in found.items():
        sizes[j] = np.median(s, axis=0)
    return sizes


def sighted_boxes(camera: np.ndarray, points: np.ndarray, sizes: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """For each point (with its metric size): the views (0..35) whose image holds its projection and its box
    ``[x, y, w, h]`` in each, clipped to the image."""
    out = []
    for point, size in zip(points, sizes):
        u, v, depth = view_pixels(np.arange(36), point - camera)
        inside = (depth > 0) & (u >= 0) & (u < IMAGE_WIDTH) & (v >= 0) & (v < IMAGE_HEIGHT)
        views = np.nonzero(inside)[0]
        w, h = size[0] * FOCAL / depth[views], size[1] * FOCAL / depth[views]
        x0, y0 = np.clip(u[views] - w / 2, 0, IMAGE_WIDTH), np.clip(v[views] - h / 2, 0, IMAGE_HEIGHT)
        x1, y1 = np.clip(u[views] + w / 2, 0, IMAGE_WIDTH), np.clip(v[views] + h / 2, 0, IMAGE_HEIGHT)
        out.append((views, np.stack([x0, y0, x1 - x0, y1 - y0], -1)))
    return out


class SightedObjects:
    """``views(scan, viewpoint) -> (36, D + 1)`` as ``ObjectObservations.views``, from the objects annotated at
    the viewpoint and those in sight (module docstring). ``objects``, ``rows`` and ``vectors``: an
    ``ObjectObservations``' annotations and name embeddings."""

    def __init__(self, source: DataSource, graphs: Mapping[str, NavGraph],
                 objects: Mapping[tuple[str, str], Sequence[AnnotatedObject]], rows: Mapping[str, int],
                 vectors: np.ndarray, max_distance: float = MAX_DISTANCE):
        self.source, self.graphs, self.objects = source, graphs, objects
        self.rows, self.vectors, self.max_distance = rows, vectors, max_distance
        self.scenes = SceneObjects(source, graphs, objects)
        self._scans: dict[str, tuple] = {}
        self.views = lru_cache(maxsize=4096)(self._views)

    def _scan(self, scan: str):
        if scan not in self._scans:
            graph, placed = self.graphs[scan], self.scenes[scan]
            listed = self.scenes.listed(scan)
            where = {oid: i for i, oid in enumerate(placed.ids)}
            at = [[] for _ in graph.ids]  # node -> placed objects listed there
            for vp, objs in listed.items():
                if vp in graph.index:
                    at[graph.index[vp]] = sorted({where[o.object_id] for o in objs if o.object_id in where})
            connectivity = load_connectivity(self.source, scan)
            if connectivity.ids != graph.ids:  # the flags are indexed as the graph's nodes
                raise ValueError(f"scan {scan}: the connectivity lists its viewpoints in another order than its graph")
            visible = connectivity.visible
            self._scans[scan] = (graph, placed, metric_sizes(graph, placed, listed), at, visible)
        return self._scans[scan]

    def sightings(self, scan: str, viewpoint: str) -> list[AnnotatedObject]:
        """The viewpoint's annotated objects, then those in sight, each with its boxes in this viewpoint's views."""
        annotated = list(self.objects.get((scan, viewpoint), []))
        graph, placed, sizes, at, visible = self._scan(scan)
        node = graph.index[viewpoint]
        own = {o.object_id for o in annotated}
        seen = sorted({j for w in np.nonzero(visible[node])[0] for j in at[w]
                       if placed.ids[j] not in own and not np.isnan(sizes[j, 0])})
        camera = graph.positions[node]
        near = [j for j in seen if np.linalg.norm(placed.positions[j] - camera) <= self.max_distance]
        boxes = sighted_boxes(camera, placed.positions[near], sizes[near])
        return annotated + [AnnotatedObject(placed.ids[j], placed.names[j], views, b)
                            for j, (views, b) in zip(near, boxes) if len(views)]

    def _views(self, scan: str, viewpoint: str) -> np.ndarray:
        return view_features(self.sightings(scan, viewpoint), self.rows, self.vectors)
