"""3-D object positions from 2-D boxes and known camera poses.

Camera model of the 36 views (pinhole, no distortion): 640x480 pixels, principal point (320, 240), focal length
``240 / tan(30 deg)``; view ``ix`` looks along heading ``(ix % 12) * 30`` degrees and elevation ``(ix // 12 - 1) * 30``
degrees from the viewpoint's camera position.

An object seen from two or more viewpoints is placed at the least-squares intersection of the rays through its
box centres, one per sighting (in the view where the box is most central): the point p minimising
``sum_i |(I - d_i d_i^T)(p - o_i)|^2``; its residual is the RMS distance from p
to those rays. An object seen from one viewpoint is placed where the ray through the bottom centre of its box meets
the floor (``height`` below the camera); so is one whose rays are near parallel or meet behind a camera. Objects
that cannot be placed (an intersection behind a camera, a floor ray
that does not point down or lands farther than ``max_floor_distance``) are dropped and counted.
"""

import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ..data.objects import IMAGE_HEIGHT, IMAGE_WIDTH, AnnotatedObject
from ..env.geometry import VIEW_ELEVATIONS, VIEW_HEADINGS
from ..env.graph import NavGraph

FOCAL = (IMAGE_HEIGHT / 2) / math.tan(math.radians(30))  # 415.69 px
CX, CY = IMAGE_WIDTH / 2, IMAGE_HEIGHT / 2


def view_axes(views: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 3) each: the world-frame forward, right and up axes of the given views' cameras."""
    h, e = VIEW_HEADINGS[views], VIEW_ELEVATIONS[views]
    forward = np.stack([np.sin(h) * np.cos(e), np.cos(h) * np.cos(e), np.sin(e)], -1)
    right = np.stack([np.cos(h), -np.sin(h), np.zeros_like(h)], -1)
    up = np.stack([-np.sin(h) * np.sin(e), -np.cos(h) * np.sin(e), np.cos(e)], -1)
    return forward, right, up


def pixel_rays(views: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(n, 3) unit world-frame directions through pixels (u right, v down) of the given views."""
    forward, right, up = view_axes(views)
    d = forward + ((u - CX) / FOCAL)[:, None] * right - ((v - CY) / FOCAL)[:, None] * up
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def view_pixels(views: np.ndarray, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Where a point at world ``offset`` (3,) from the camera lands in each of the given views: pixel ``u``,
    ``v`` and its depth along the view's axis (the inverse of ``pixel_rays``; meaningless where depth <= 0)."""
    forward, right, up = view_axes(views)
    depth = forward @ offset
    safe = np.where(depth > 0, depth, 1.0)
    return CX + FOCAL * (right @ offset) / safe, CY - FOCAL * (up @ offset) / safe, depth


def intersect_rays(origins: np.ndarray, directions: np.ndarray,
                   min_spread: float = 1e-3) -> tuple[np.ndarray, float] | None:
    """Least-squares intersection of rays (n >= 2, unit directions): (point, RMS distance to the rays), or None
    when the rays are too close to parallel to fix a depth (smallest eigenvalue of the normal matrix below
    ``min_spread``, about two rays 2.5 degrees apart)."""
    proj = np.eye(3)[None] - directions[:, :, None] * directions[:, None, :]  # (n, 3, 3)
    normal = proj.sum(0)
    if np.linalg.eigvalsh(normal)[0] < min_spread:
        return None
    point = np.linalg.solve(normal, np.einsum("nij,nj->i", proj, origins))
    off = np.einsum("nij,nj->ni", proj, point - origins)
    return point, float(np.sqrt((off**2).sum(1).mean()))


@dataclass(frozen=True)
class ScanObjects:
    """The placed objects of one scan."""

    scan: str
    ids: tuple[str, ...]
    names: tuple[str, ...]
    positions: np.ndarray  # (M, 3) world frame, metres
    residuals: np.ndarray  # (M,) RMS ray distance (multi-view); NaN for floor placements
    viewpoints: np.ndarray  # (M,) how many viewpoints saw it
    dropped: int  # objects seen but not placed


def place_objects(graph: NavGraph, objects: Mapping[str, Sequence[AnnotatedObject]],
                  max_floor_distance: float = 15.0) -> ScanObjects:
    """``objects`` maps each viewpoint of ``graph``'s scan to its annotated objects."""
    sightings = defaultdict(list)  # object id -> [(viewpoint node, AnnotatedObject)]
    for vp, objs in objects.items():
        if vp in graph.index:
            for o in objs:
                sightings[o.object_id].append((graph.index[vp], o))
    ids, names, points, residuals, counts, dropped = [], [], [], [], [], 0
    for oid in sorted(sightings, key=_natural):
        seen = sightings[oid]
        nodes = {node for node, _ in seen}
        placed = _multi_view(graph, seen) if len(nodes) >= 2 else None
        if placed is None:  # seen once, or rays that do not fix a point: fall back to the floor contact
            placed = _floor(graph, seen[0][0], seen[0][1], max_floor_distance)
        if placed is None:
            dropped += 1
            continue
        ids.append(oid)
        names.append(seen[0][1].name)
        points.append(placed[0])
        residuals.append(placed[1])
        counts.append(len(nodes))
    return ScanObjects(graph.scan, tuple(ids), tuple(names), np.array(points).reshape(-1, 3),
                       np.array(residuals, dtype=float), np.array(counts, dtype=int), dropped)


def _multi_view(graph, seen):
    # One ray per sighting, through the box centre in the view where that centre is closest to the image
    # centre: a box cut by the image border has its centre off the object, which costs ~15 cm of residual.
    origins, dirs = [], []
    for node, o in seen:
        cx, cy = o.boxes[:, 0] + o.boxes[:, 2] / 2, o.boxes[:, 1] + o.boxes[:, 3] / 2
        k = int(np.argmin((cx - CX) ** 2 + (cy - CY) ** 2))
        dirs.append(pixel_rays(o.views[k:k + 1], cx[k:k + 1], cy[k:k + 1])[0])
        origins.append(graph.positions[node])
    origins, dirs = np.array(origins), np.array(dirs)
    hit = intersect_rays(origins, dirs)
    if hit is None:
        return None
    point, residual = hit
    if (np.einsum("ni,ni->n", point - origins, dirs) <= 0).any():
        return None  # behind a camera that saw it: the boxes do not agree
    return point, residual


def _floor(graph, node, o, max_distance):
    # Prefer a box whose bottom edge is inside the image (a cut box hides the floor contact), then the largest.
    bottom = o.boxes[:, 1] + o.boxes[:, 3]
    best = max(range(len(o.views)), key=lambda k: (bottom[k] < IMAGE_HEIGHT - 1, o.boxes[k, 2] * o.boxes[k, 3]))
    d = pixel_rays(o.views[best:best + 1], o.boxes[best:best + 1, 0] + o.boxes[best:best + 1, 2] / 2,
                   bottom[best:best + 1])[0]
    if d[2] >= -1e-6:
        return None
    origin = graph.positions[node]
    t = -graph.heights[node] / d[2]
    point = origin + t * d
    if np.hypot(*(point - origin)[:2]) > max_distance:
        return None
    return point, math.nan


def _natural(oid: str):
    return (0, int(oid)) if oid.isdigit() else (1, oid)


def group_by_scan(objects: Mapping[tuple[str, str], Sequence[AnnotatedObject]]) -> dict[str, dict[str, list]]:
    """``{(scan, viewpoint): objects}`` regrouped as ``{scan: {viewpoint: objects}}``."""
    out: dict[str, dict[str, list]] = defaultdict(dict)
    for (scan, vp), objs in objects.items():
        out[scan][vp] = list(objs)
    return dict(out)


def placement_report(placed: Sequence[ScanObjects]) -> dict:
    """How many objects were placed, and the multi-view residuals (metres)."""
    res = np.concatenate([p.residuals for p in placed]) if placed else np.zeros(0)
    multi = res[~np.isnan(res)]
    return {
        "scans": len(placed),
        "placed": int(sum(len(p.ids) for p in placed)),
        "placed_multi_view": int(len(multi)),
        "placed_on_floor": int(np.isnan(res).sum()),
        "dropped": int(sum(p.dropped for p in placed)),
        "residual_median_m": round(float(np.median(multi)), 4) if len(multi) else None,
        "residual_p90_m": round(float(np.percentile(multi, 90)), 4) if len(multi) else None,
    }
