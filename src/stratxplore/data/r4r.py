"""R4R ("Room-for-Room"): longer paths made by joining two R2R paths of the same scan (Jain et al., 2019).

Two paths join when the geodesic distance from the end of the first to the start of the second is at most
``max_gap`` (3.0 m). The joined path is the first path, the shortest path between them, then the second path,
with no node repeated at the joins; every instruction of the first is followed by every instruction of the
second (9 per joined path); the heading is the first path's. As in the published generator, a path may be
joined with itself, and ``path_id`` is the running index of the output.

The geodesics come from the caller (``env.GraphStore`` in practice): this layer sits below ``env``.
"""

import collections
from collections.abc import Mapping
from typing import Protocol

from .errors import DataError
from .r2r import NavPath


class Geodesics(Protocol):
    def distance(self, a: str, b: str) -> float: ...

    def path(self, a: str, b: str) -> list[str]: ...


def generate_r4r(paths: list[NavPath], graphs: Mapping[str, Geodesics], max_gap: float = 3.0) -> list[dict]:
    """R4R records (R2R fields plus ``shortest_path``, ``shortest_path_distance``, ``first_path_id``,
    ``second_path_id``), in the order of the input paths."""
    by_scan: dict[str, list[NavPath]] = collections.defaultdict(list)
    for p in paths:
        if p.distance is None or len(p.path) < 2:
            raise DataError("R4R input", f"path_id {p.path_id}", "needs a full reference path with its distance")
        by_scan[p.scan].append(p)
    out: list[dict] = []
    for scan, group in by_scan.items():
        graph = graphs[scan]
        for first in group:
            for second in group:
                gap = graph.distance(first.path[-1], second.path[0])
                if gap > max_gap:
                    continue
                bridge = graph.path(first.path[-1], second.path[0])
                out.append({
                    "path_id": len(out),
                    "scan": scan,
                    "path": list(first.path[:-1]) + bridge + list(second.path[1:]),
                    "heading": first.heading,
                    "distance": first.distance + gap + second.distance,
                    "instructions": [a.strip() + " " + b.strip()
                                     for a in first.instructions for b in second.instructions],
                    "shortest_path": graph.path(first.path[0], second.path[-1]),
                    "shortest_path_distance": graph.distance(first.path[0], second.path[-1]),
                    "first_path_id": first.path_id,
                    "second_path_id": second.path_id,
                })
    return out


def r4r_stats(records: list[dict]) -> dict:
    n = max(len(records), 1)
    return {
        "paths": len(records),
        "instructions": sum(len(r["instructions"]) for r in records),
        "scans": len({r["scan"] for r in records}),
        "mean_distance_m": round(sum(r["distance"] for r in records) / n, 3),
        "mean_path_nodes": round(sum(len(r["path"]) for r in records) / n, 3),
        "mean_shortest_path_distance_m": round(sum(r["shortest_path_distance"] for r in records) / n, 3),
    }
