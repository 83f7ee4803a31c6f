"""View features from the objects annotated in each of a viewpoint's 36 views.

Per view: the embeddings of the visible objects, averaged with their box areas as weights, plus one channel, the
view's *coverage*: the summed box area over the image area (0 when no object is seen; it can pass 1 where boxes
overlap). Coverage is also the weight that turns view features back into the area-weighted pool over all the
viewpoint's object boxes, the node feature of the global graph.
"""

from collections.abc import Mapping, Sequence

import numpy as np

from ..data.errors import DataError
from ..data.objects import IMAGE_HEIGHT, IMAGE_WIDTH, AnnotatedObject
from ..env.geometry import VIEWS

IMAGE_AREA = float(IMAGE_WIDTH * IMAGE_HEIGHT)


def object_boxes(objects: Sequence[AnnotatedObject], name_rows: Mapping[str, int]):
    """Flatten a viewpoint's (object, view) boxes: view index, embedding row, box area, object index."""
    views = [o.views for o in objects]
    if not views:
        empty = np.zeros(0, np.int64)
        return empty, empty, np.zeros(0), empty
    unknown = [o for o in objects if o.name not in name_rows]
    if unknown:
        raise DataError("object vocabulary", f"object {unknown[0].object_id}",
                        f"name {unknown[0].name!r} has no embedding (build the vocabulary from these annotations)")
    view = np.concatenate(views)
    row = np.concatenate([np.full(len(o.views), name_rows[o.name]) for o in objects])
    area = np.concatenate([o.boxes[:, 2] * o.boxes[:, 3] for o in objects])
    owner = np.concatenate([np.full(len(o.views), i) for i, o in enumerate(objects)])
    return view, row, area, owner


def view_features(objects: Sequence[AnnotatedObject], name_rows: Mapping[str, int], vectors: np.ndarray) -> np.ndarray:
    """(36, D + 1) float32: area-weighted mean object embedding per view, then coverage."""
    dim = vectors.shape[1]
    out = np.zeros((VIEWS, dim + 1), np.float32)
    view, row, area, _ = object_boxes(objects, name_rows)
    if len(view) == 0:
        return out
    sums = np.zeros((VIEWS, dim))
    np.add.at(sums, view, vectors[row] * area[:, None])
    weight = np.bincount(view, weights=area, minlength=VIEWS)
    seen = weight > 0
    out[seen, :dim] = sums[seen] / weight[seen, None]
    out[:, dim] = weight / IMAGE_AREA
    return out


def node_feature(views: np.ndarray, has_coverage: bool = True) -> np.ndarray:
    """(D,) pooled over the 36 views: coverage-weighted for our features (the area-weighted pool over every box),
    a plain mean for features without a coverage channel (a user's ViT/CLIP store)."""
    if not has_coverage:
        return views.mean(0)
    feats, coverage = views[:, :-1], views[:, -1]
    total = coverage.sum()
    return (coverage @ feats / total).astype(np.float32) if total > 0 else np.zeros(feats.shape[1], np.float32)
