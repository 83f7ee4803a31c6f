"""Speaker-free augmentation: R2R-style paths sampled in the training houses, with instructions written from the
turns along them and the annotated objects in sight, in place of the speaker-generated data the field trains on
(EnvDrop's, which cannot be downloaded here).

A path is the shortest path between two viewpoints of a training house, 4 to 6 moves apart, from a random heading
(as R2R's). Its instruction is one clause per run of moves: the turn that starts it (from the agent's heading to the
first move's: straight, left, right, around; stairs where it climbs or descends more than a metre), the object the
agent walks toward at the run's end (the largest box in the view toward its last move), and where it stops (the
largest object in sight at the goal). Three phrasings per path, drawn by the seed. The paths are written in R2R's
format, so they read as any split does (``parse_paths``) and train as train does (``TrainConfig.augment``).
"""

import math
import random
from collections.abc import Mapping, Sequence

import numpy as np

from ..data.heldout import HELDOUT_SCANS
from ..data.objects import AnnotatedObject
from ..env.geometry import wrap_angle
from ..env.graph import NavGraph

# Objects that are everywhere and locate nothing.
NOT_LANDMARKS = frozenset({"wall", "floor", "ceiling", "unknown", "objects", "misc", "void", "remove", "frame",
                           "light", "ceiling light", "door frame", "window frame", "baseboard", "molding"})
MOVES = (4, 6)  # moves per path, as most of R2R's
STAIRS = 1.0  # metres of climb or descent over a move that make it the stairs
TURNS = {"straight": ("walk straight", "go forward", "continue straight"),
         "left": ("turn left", "go left", "take a left"),
         "right": ("turn right", "go right", "take a right"),
         "around": ("turn around", "turn back", "go back the other way"),
         "up": ("go up the stairs", "walk up the stairs", "take the stairs up"),
         "down": ("go down the stairs", "walk down the stairs", "take the stairs down")}
TOWARD = ("toward the {}", "past the {}", "to the {}")
STOP = ("Stop next to the {}.", "Wait by the {}.", "Stop when you reach the {}.")
STOP_PLAIN = ("Stop there.", "Wait there.", "Stop.")


def turn(before: float, after: float, climb: float) -> str:
    """The move's kind: the change of heading from ``before`` to ``after`` (radians, clockwise), or the stairs."""
    if climb > STAIRS:
        return "up"
    if climb < -STAIRS:
        return "down"
    delta = math.degrees(wrap_angle(after - before))
    if abs(delta) < 30:
        return "straight"
    if abs(delta) > 135:
        return "around"
    return "right" if delta > 0 else "left"


def landmark(objects: Sequence[AnnotatedObject], views: Sequence[int] = range(12, 24)) -> str | None:
    """The object with the largest box in ``views`` (by default the horizon's), other than those that locate
    nothing."""
    best, area = None, 0.0
    for o in objects:
        if o.name in NOT_LANDMARKS:
            continue
        for v, box in zip(o.views.tolist(), o.boxes.tolist()):
            if v in views and box[2] * box[3] > area:
                best, area = o.name, box[2] * box[3]
    return best


def ahead(view: int) -> tuple[int, ...]:
    """The views around ``view``'s heading, at its elevation: what lies ahead along a move."""
    row = view - view % 12
    return tuple(row + (view + k) % 12 for k in (-1, 0, 1))


def describe_path(graph: NavGraph, path: Sequence[int], heading: float,
                  objects: Mapping[tuple[str, str], Sequence[AnnotatedObject]], rng: random.Random) -> str:
    """One instruction for ``path`` (graph nodes) walked from ``heading``."""
    hops = [next(h for h in graph.hops[a] if h.target == b) for a, b in zip(path[:-1], path[1:])]
    kinds, here = [], heading
    for a, b, hop in zip(path[:-1], path[1:], hops):
        kinds.append(turn(here, hop.heading, graph.positions[b][2] - graph.positions[a][2]))
        here = hop.heading
    clauses, i = [], 0
    while i < len(kinds):  # a run: a turn (or the stairs) and the straight moves after it
        j = i + 1
        while j < len(kinds) and kinds[j] == "straight" and kinds[i] not in ("up", "down"):
            j += 1
        last = hops[j - 1]  # what lies ahead on the run's last move: seen from where it starts, else where it ends
        seen = (landmark(objects.get((graph.scan, graph.ids[path[j - 1]]), ()), ahead(last.view))
                or landmark(objects.get((graph.scan, graph.ids[path[j]]), ()), ahead(last.view)))
        words = rng.choice(TURNS[kinds[i]])
        if seen and rng.random() < 0.8:  # "walk straight past the X", "turn left and walk past the X"
            words += (" " if kinds[i] == "straight" else " and walk ") + rng.choice(TOWARD).format(seen)
        clauses.append(words[0].upper() + words[1:] + ".")
        i = j
    goal = landmark(objects.get((graph.scan, graph.ids[path[-1]]), ()))
    clauses.append(rng.choice(STOP).format(goal) if goal else rng.choice(STOP_PLAIN))
    return " ".join(clauses)


def sample_paths(graphs: Mapping[str, NavGraph], scans: Sequence[str],
                 objects: Mapping[tuple[str, str], Sequence[AnnotatedObject]], n: int, seed: int = 0,
                 instructions: int = 3) -> list[dict]:
    """``n`` R2R records on ``scans`` (never a held-out house), each with ``instructions`` phrasings."""
    held = sorted(set(scans) & HELDOUT_SCANS)
    if held:
        raise ValueError(f"the held-out houses are in no training set: {', '.join(held)}")
    rng, out = random.Random(seed), []
    while len(out) < n:
        graph = graphs[rng.choice(sorted(scans))]
        start = rng.randrange(len(graph))
        ends = [j for j in rng.sample(range(len(graph)), len(graph)) if np.isfinite(graph.distances[start, j])]
        path = next((p for j in ends if MOVES[0] <= len(p := graph.path_nodes(start, j)) - 1 <= MOVES[1]), None)
        if path is None:
            continue
        heading = rng.uniform(0, 2 * math.pi)
        out.append({"path_id": f"sf{len(out)}", "scan": graph.scan, "path": [graph.ids[v] for v in path],
                    "heading": heading, "distance": float(graph.distances[path[0], path[-1]]),
                    "instructions": [describe_path(graph, path, heading, objects, rng) for _ in range(instructions)]})
    return out
