"""Knowledge vectors: what a direction shows, as the sum of the embeddings of its top-K objects by box area.

They are the input of the scene-object memory (``docs/recovery.md``). A *frontier*'s knowledge is the sum of the
directions that point to it (from every visited node that has seen it); a *visited* node's knowledge is the sum of
its directions that hold no candidate.
"""

from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from ..data.objects import AnnotatedObject
from ..env.geometry import VIEWS
from .view_features import object_boxes

TOP_K = 5


def direction_knowledge(objects: Sequence[AnnotatedObject], name_rows: Mapping[str, int], vectors: np.ndarray,
                        top_k: int = TOP_K) -> np.ndarray:
    """(36, D) float32: per view, the sum of the embeddings of the ``top_k`` objects with the largest boxes there."""
    out = np.zeros((VIEWS, vectors.shape[1]), np.float32)
    view, row, area, _ = object_boxes(objects, name_rows)
    if len(view) == 0:
        return out
    # Sort by view, then by area (largest first, ties by row for determinism); keep the first top_k of each view.
    order = np.lexsort((row, -area, view))
    view, row = view[order], row[order]
    rank = np.arange(len(view)) - np.searchsorted(view, view)
    keep = rank < top_k
    np.add.at(out, view[keep], vectors[row[keep]])
    return out


def frontier_knowledge(observations: Iterable[tuple[np.ndarray, int]]) -> np.ndarray:
    """Sum of ``knowledge[view]`` over the (36, D) knowledge of each visited node that sees the frontier and
    the view that points to it."""
    total = None
    for knowledge, view in observations:
        total = knowledge[view].copy() if total is None else total + knowledge[view]
    if total is None:
        raise ValueError("a frontier needs at least one observing node")
    return total


def visited_knowledge(knowledge: np.ndarray, candidate_views: Iterable[int]) -> np.ndarray:
    """Sum over the directions of a visited node that hold no candidate."""
    mask = np.ones(len(knowledge), bool)
    mask[list(candidate_views)] = False
    return knowledge[mask].sum(0)
