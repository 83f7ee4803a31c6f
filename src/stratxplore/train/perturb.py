"""Deviation-prediction data: ground-truth paths perturbed by a detour, with a label on every node walked.

Follow the path to a random node, detour to one of three kinds of place, then rejoin the rest of the path by the
shortest path:
- ``backtrack``: a node of the path seen earlier;
- ``frontier``: a neighbour of the detour node that is not on the path;
- ``nearby``: a node within ``nearby_radius`` metres that is not a neighbour (reached by its shortest path).
Labels: on track (0) on the path, before the detour and from the first path node the way back reaches; deviated
(1) on the way out, from leaving the path to the detour's end (walking back along the path included: it is not
where the path goes); recovering (2) on the way back, off the path.
"""

import random
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

from ..env.graph import NavGraph
from ..recovery.targets import DEVIATED, ON_TRACK, RECOVERING

KINDS = ("backtrack", "frontier", "nearby")


@dataclass(frozen=True)
class Perturbed:
    route: list[int]  # node indices walked, start first
    labels: list[int]  # one per node of the route
    kind: str
    detour_at: int  # index in the route where the agent leaves the path


def perturb_path(graph: NavGraph, path: Sequence[int], rng: random.Random, nearby_radius: float = 3.0,
                 kinds: Sequence[str] = KINDS) -> Perturbed | None:
    """A perturbed walk of ``path`` (node indices), or None when the path admits no detour of the drawn kind."""
    if len(path) < 2:
        return None
    on_path = set(path)
    kind = rng.choice(list(kinds))
    i = rng.randrange(1, len(path)) if kind == "backtrack" else rng.randrange(0, len(path) - 1)
    here = path[i]
    if kind == "backtrack":
        options = list(path[:i])
    elif kind == "frontier":
        options = [int(j) for j in graph.neighbours[here] if j not in on_path]
    else:
        near = (graph.distances[here] <= nearby_radius) & (graph.distances[here] > 0)
        options = [int(j) for j in near.nonzero()[0] if j not in on_path and j not in graph.adjacent[here]]
    if not options:
        return None
    away = rng.choice(options)
    out_leg = graph.path_nodes(here, away)[1:]
    rejoin = min(range(i, len(path)), key=lambda k: (graph.distances[away, path[k]] + _rest(graph, path, k), -k))
    if kind == "backtrack":
        rejoin = max(rejoin, i)  # go forward again from where the agent turned back
    back_leg = graph.path_nodes(away, path[rejoin])[1:]
    route = list(path[:i + 1]) + out_leg + back_leg + list(path[rejoin + 1:])
    labels = [ON_TRACK] * (i + 1) + [DEVIATED] * len(out_leg)
    labels += [ON_TRACK if n in on_path else RECOVERING for n in back_leg]
    labels += [ON_TRACK] * (len(path) - rejoin - 1)
    return Perturbed(route, labels, kind, i + 1)


def _rest(graph: NavGraph, path: Sequence[int], k: int) -> float:
    return sum(graph.distances[a, b] for a, b in zip(path[k:-1], path[k + 1:]))


def kind_distribution(samples: Sequence[Perturbed | None]) -> dict[str, int]:
    counts = Counter(s.kind if s is not None else "none" for s in samples)
    return {k: counts.get(k, 0) for k in (*KINDS, "none")}
