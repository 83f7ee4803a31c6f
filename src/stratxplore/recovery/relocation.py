"""The way back after a relocation (not the paper's; ``RecoveryConfig.relocated_return_steps``).

An agent that finds itself where its last move did not take it (a kidnapping) can walk back to where that move
should have taken it, and go on from there with its plan and memories as they were. Where its known graph holds a
route back, it walks that route. Where it does not (it landed in a part of the building it has not seen), it moves
one step at a time to the candidate nearest to that node in a straight line, until its known graph holds a route,
for at most a fixed number of moves. numpy and the standard library only.
"""

from collections.abc import Collection, Mapping, Sequence

import numpy as np

Point = tuple[float, float, float]


def step_toward(candidates: Sequence[str], points: Mapping[str, Point], target: Point,
                avoid: Collection[str] = ()) -> str | None:
    """The candidate nearest to ``target`` in a straight line (metres, 3-D: a floor away is far), among those not in
    ``avoid`` and with a known point; ties go to the earlier candidate. None where there is none."""
    best, best_distance = None, np.inf
    for c in candidates:
        if c in avoid or c not in points:
            continue
        distance = float(np.linalg.norm(np.subtract(points[c], target)))
        if distance < best_distance:
            best, best_distance = c, distance
    return best
