"""Matterport3D connectivity graphs (``connectivity/<scan>_connectivity.json``), validated on load."""

import math
from dataclasses import dataclass

import numpy as np

from .errors import DataError
from .source import DataSource


@dataclass(frozen=True)
class Connectivity:
    """The included viewpoints of one scan.

    ``positions[i]`` is viewpoint ``ids[i]``'s camera position (x, y, z; z up, metres), ``heights[i]`` the
    camera's height above the floor, ``navigable[i, j]`` whether the agent may move from i to j, ``visible[i, j]``
    whether camera j is in sight of camera i (the simulator's ``visible``; None where a caller built the graph by
    hand).
    """

    scan: str
    ids: tuple[str, ...]
    positions: np.ndarray  # (N, 3) float64
    heights: np.ndarray  # (N,) float64
    navigable: np.ndarray  # (N, N) bool
    visible: np.ndarray | None = None  # (N, N) bool


def connectivity_file(scan: str) -> str:
    return f"connectivity/{scan}_connectivity.json"


def load_connectivity(source: DataSource, scan: str) -> Connectivity:
    rel = connectivity_file(scan)
    if not source.exists(rel):
        raise DataError(str(source.root / rel), None, f"no connectivity for scan {scan!r}")
    records = source.read_json(rel)
    return parse_connectivity(records, scan, str(source.path(rel)))


def parse_connectivity(records, scan: str, where: str) -> Connectivity:
    if not isinstance(records, list) or not records:
        raise DataError(where, None, "expected a non-empty JSON list of viewpoint records")
    n = len(records)
    seen: set[str] = set()
    for i, rec in enumerate(records):
        _check_record(rec, i, n, where, seen)
    keep = [i for i, rec in enumerate(records) if rec["included"]]
    if not keep:
        raise DataError(where, None, "no record has included: true")
    ids = tuple(records[i]["image_id"] for i in keep)
    poses = np.array([records[i]["pose"] for i in keep], dtype=np.float64)
    positions = poses[:, [3, 7, 11]]
    heights = np.array([records[i]["height"] for i in keep], dtype=np.float64)
    unobstructed = np.array([records[i]["unobstructed"] for i in keep], dtype=bool)[:, keep]
    np.fill_diagonal(unobstructed, False)
    visible = np.array([records[i].get("visible", [False] * n) for i in keep], dtype=bool)[:, keep]
    np.fill_diagonal(visible, False)
    return Connectivity(scan, ids, positions, heights, unobstructed, visible)


def _check_record(rec, i: int, n: int, where: str, seen: set[str]) -> None:
    def fail(problem: str):
        name = rec.get("image_id") if isinstance(rec, dict) else None
        raise DataError(where, f"record {i}" + (f" ({name})" if isinstance(name, str) else ""), problem)

    if not isinstance(rec, dict):
        fail("is not a JSON object")
    for key in ("image_id", "pose", "included", "unobstructed", "height"):
        if key not in rec:
            fail(f"missing field {key!r}")
    if not isinstance(rec["image_id"], str) or not rec["image_id"]:
        fail("'image_id' must be a non-empty string")
    if rec["image_id"] in seen:
        fail(f"duplicate image_id {rec['image_id']!r}")
    seen.add(rec["image_id"])
    _check_values(rec, n, fail)


def _check_values(rec: dict, n: int, fail) -> None:
    if not isinstance(rec["included"], bool):
        fail("'included' must be true or false")
    pose = rec["pose"]
    if not isinstance(pose, list) or len(pose) != 16 or not all(_finite(v) for v in pose):
        fail("'pose' must be 16 finite numbers (a row-major 4x4 matrix)")
    for key in ("unobstructed", "visible"):
        flags = rec.get(key, [False] * n)
        if not isinstance(flags, list) or len(flags) != n or not all(isinstance(f, bool) for f in flags):
            fail(f"{key!r} must be {n} booleans, one per record")
    if not _finite(rec["height"]):
        fail("'height' must be a finite number")


def _finite(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
