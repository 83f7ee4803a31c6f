"""Per-viewpoint Matterport3D object annotations (``objects/reverie_bboxes.json``), validated on load.

Each viewpoint lists the objects visible from it with, per view (0..35), a 2-D box ``[x, y, w, h]`` in the
640x480 image of that view. Entries with no visible view are listed by the source but seen nowhere: skipped.
"""

from dataclasses import dataclass

import numpy as np

from .errors import DataError
from .source import DataSource

OBJECTS_FILE = "objects/reverie_bboxes.json"
IMAGE_WIDTH, IMAGE_HEIGHT = 640, 480


@dataclass(frozen=True)
class AnnotatedObject:
    object_id: str  # unique within a scan: the same physical object keeps its id across viewpoints
    name: str  # words joined by '#' in the source, here by spaces ("kitchen cabinet")
    views: np.ndarray  # (k,) int view indices where it is visible
    boxes: np.ndarray  # (k, 4) float [x, y, w, h] per view, pixels


def load_objects(source: DataSource) -> dict[tuple[str, str], list[AnnotatedObject]]:
    """``{(scan, viewpoint): [objects]}`` for every annotated viewpoint (possibly with no visible object)."""
    raw = source.read_json(OBJECTS_FILE)
    return parse_objects(raw, str(source.path(OBJECTS_FILE)))


def parse_objects(raw, where: str) -> dict[tuple[str, str], list[AnnotatedObject]]:
    if not isinstance(raw, dict):
        raise DataError(where, None, "expected a JSON object keyed '<scan>_<viewpoint>'")
    out = {}
    for key, objects in raw.items():
        scan, sep, viewpoint = key.partition("_")
        if not sep or not scan or not viewpoint:
            raise DataError(where, f"key {key!r}", "expected '<scan>_<viewpoint>'")
        if not isinstance(objects, dict):
            raise DataError(where, f"key {key!r}", "expected an object keyed by object id")
        out[scan, viewpoint] = [o for oid, rec in objects.items() if (o := _parse_object(rec, key, oid, where))]
    return out


def _parse_object(rec, key: str, oid: str, where: str) -> AnnotatedObject | None:
    def fail(problem: str):
        raise DataError(where, f"key {key!r}, object {oid}", problem)

    if not isinstance(rec, dict) or not {"name", "visible_pos", "bbox2d"} <= rec.keys():
        fail("must be an object with 'name', 'visible_pos' and 'bbox2d'")
    name, views, boxes = rec["name"], rec["visible_pos"], rec["bbox2d"]
    if not isinstance(name, str) or not name.strip("# "):
        fail("'name' must be a non-empty string")
    if not isinstance(views, list) or not all(isinstance(v, int) and 0 <= v < 36 for v in views):
        fail("'visible_pos' must be a list of view indices 0..35")
    if not isinstance(boxes, list) or len(boxes) != len(views):
        fail(f"'bbox2d' must hold one box per visible view ({len(views)})")
    for b in boxes:
        if not (isinstance(b, list) and len(b) == 4 and all(isinstance(x, (int, float)) for x in b)):
            fail("each box in 'bbox2d' must be [x, y, w, h]")
    if not views:
        return None
    return AnnotatedObject(str(oid), " ".join(w for w in name.split("#") if w), np.array(views, dtype=np.int64),
                           np.array(boxes, dtype=np.float64))
