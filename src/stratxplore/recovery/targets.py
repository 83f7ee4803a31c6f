"""Training targets the recovery module defines (used by the training code; numpy only)."""

from typing import Literal

import numpy as np

ON_TRACK, DEVIATED, RECOVERING = 0, 1, 2


def confidence_targets(distance_to_path: np.ndarray, d_max: float = 3.0,
                       variant: Literal["one_minus_distance", "softmax"] = "one_minus_distance") -> np.ndarray:
    """Target of S_conf per candidate from d_c, its distance to the nearest ground-truth node.

    Paper: y = 1 - d_c / d_max, clipped to [0, 1] (d_max = 3 m, the success radius, by default).
    Released code: a softmax over the candidates of -d_c.
    """
    d = np.asarray(distance_to_path, dtype=float)
    if variant == "softmax":
        z = np.exp(-(d - d.min()))
        return z / z.sum()
    return np.clip(1.0 - d / d_max, 0.0, 1.0)


def deviation_label_codes(swapped: bool = False) -> dict[str, int]:
    """Class ids of the deviation head: on track 0, deviated 1, recovering 2 (the released code swaps 1 and 2)."""
    return {"on_track": ON_TRACK, "deviated": RECOVERING if swapped else DEVIATED,
            "recovering": DEVIATED if swapped else RECOVERING}


def passed_index(reference: list[int], visited: set[int] | frozenset[int]) -> int:
    """The furthest position along the reference path that the agent has stood on (-1 before any)."""
    return max((k for k, node in enumerate(reference) if node in visited), default=-1)


def remaining_reference(reference: list[int], visited: set[int] | frozenset[int]) -> list[int]:
    """The part of the reference path not yet passed: after the furthest reference node the agent has stood on
    (the goal alone once it has been reached)."""
    k = passed_index(reference, visited)
    return reference[k + 1:] or reference[-1:]


def progress_targets(here_to_candidate: np.ndarray, candidate_to_goal: np.ndarray, here_to_goal: float,
                     candidate_to_remaining: np.ndarray, radius: float = 1.5) -> np.ndarray:
    """The progress-aware target of S_conf per candidate: 1 when moving to it keeps the agent on a shortest path to
    the goal (``d(here, c) + d(c, goal) = d(here, goal)``) or brings it within ``radius`` metres of the part of the
    reference path not yet passed, else 0 (trained with binary cross-entropy)."""
    on_shortest = np.asarray(here_to_candidate) + np.asarray(candidate_to_goal) <= here_to_goal + 1e-6
    return (on_shortest | (np.asarray(candidate_to_remaining) <= radius)).astype(np.float32)


def remaining_targets(candidate_to_remaining: np.ndarray, d_max: float = 3.0) -> np.ndarray:
    """The remaining-path target of S_conf per candidate: the paper's ``1 - d_c / d_max`` (clipped to [0, 1]) with
    d_c measured to the part of the reference path not yet passed (binary cross-entropy to it).

    Why beside the other two: the paper's d_c reaches any reference node, so walking back along the path scores
    as well as going on; and from any node but the goal the first hop of a shortest path to the goal is a
    candidate, so the progress target's largest value is 1 wherever the agent is (on the committed planner's
    val_seen steps, 99% of them): a head that learns it says nothing about being lost. As a detector of being on
    course, the largest target over the candidates reaches a ROC AUC of 0.86 on those steps; the progress
    target's 0.49 and the paper's 0.74 (``tools/confidence_target_bound.py``)."""
    return np.clip(1.0 - np.asarray(candidate_to_remaining, dtype=float) / d_max, 0.0, 1.0).astype(np.float32)


def off_course(here_to_remaining: float, threshold: float = 3.0) -> bool:
    """Off course: more than ``threshold`` metres (geodesic) from every reference node not yet passed."""
    return here_to_remaining > threshold


def is_lost(candidate_to_remaining: np.ndarray, visited: np.ndarray, threshold: float = 3.0) -> bool:
    """Lost: no candidate the agent has not stood on is within ``threshold`` metres (geodesic) of the reference not
    yet passed, so that no move from here is on course (true at a dead end). It is where the ground-truth switch of
    ``study ablations`` fires, and what the progress detector (``study detector``) learns to predict."""
    d, visited = np.asarray(candidate_to_remaining, dtype=float), np.asarray(visited, dtype=bool)
    return not bool(np.any((d <= threshold) & ~visited))
