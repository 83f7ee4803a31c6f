"""A learned choice of frontier (``frontier_choice="learned"``; not the paper's): a linear score over what the
module knows of each frontier, ``w . x_f``, fit on a planner's own recovery decisions so that the best-scored
frontier is the one closest to the goal.

Why: with the planner's own confidence, exploring to the frontier closest to the goal would add 10.5 SR on the
400-episode R2R val_unseen sample of `study ablations`, where the paper's ``S`` picks no better than the nearest
frontier. The fit is a
conditional logit (McFadden): ``P(f) = softmax_f(w . x_f)`` over the frontiers of one decision, maximising the
log-probability of the frontier closest to the goal, with an L2 penalty, by Newton's method (the objective is
concave; numpy only, as the rest of the module). A per-decision constant drops out of the softmax, so only
differences between a decision's frontiers matter.
"""

from collections.abc import Sequence

import numpy as np

from .config import LEARNED_FEATURES
from .frontier import FrontierScore

PLANNER_FLOOR = 1e-6  # log of a whole-map planner's score: a frontier it does not score counts as this


def frontier_features(ranked: Sequence[FrontierScore]) -> np.ndarray:
    """(n, len(LEARNED_FEATURES)) features of a decision's frontiers, in ``LEARNED_FEATURES`` order."""
    return np.array([[f.action, f.recency, np.log(max(f.novelty, 1.0)), f.alignment, f.probability,
                      np.log1p(f.distance), f.confidence, np.log(max(f.planner, PLANNER_FLOOR))]
                     for f in ranked], dtype=float).reshape(len(ranked), len(LEARNED_FEATURES))


def learned_choice(ranked: Sequence[FrontierScore], weights: Sequence[float]) -> int:
    """Index in ``ranked`` of the frontier with the largest ``w . x_f`` (ties: the earlier, i.e. the better S)."""
    return int(np.argmax(frontier_features(ranked) @ np.asarray(weights, dtype=float)))


def fit_frontier_weights(decisions: Sequence[tuple[np.ndarray, int]], l2: float = 1e-3,
                         iterations: int = 50) -> np.ndarray:
    """Weights maximising ``sum log softmax(X w)[best] - l2 |w|^2 * len(decisions)`` over ``decisions`` (each: the
    (n, k) features of its frontiers and the index of the one to pick). Features are standardised for the fit (so
    that the penalty treats them alike) and the weights returned for the raw features."""
    usable = [(x, best) for x, best in decisions if len(x) > 1]  # one frontier: nothing to learn
    if not usable:
        raise ValueError("no decision with more than one frontier to fit the frontier scorer on")
    stacked = np.concatenate([x for x, _ in usable])
    scale = stacked.std(axis=0)
    scale[scale == 0] = 1.0
    z = (stacked - stacked.mean(axis=0)) / scale  # (N, k), every decision's rows one after the other
    starts = np.cumsum([0] + [len(x) for x, _ in usable])[:-1]
    sizes = np.diff(np.append(starts, len(z)))
    picked = starts + np.array([best for _, best in usable])
    penalty = l2 * len(usable)

    def objective(w):  # -log-likelihood + penalty, the softmax of each decision's rows
        logits = z @ w
        top = np.maximum.reduceat(logits, starts)
        e = np.exp(logits - np.repeat(top, sizes))
        norm = np.add.reduceat(e, starts)
        return (np.log(norm) + top - logits[picked]).sum() + penalty * w @ w, e / np.repeat(norm, sizes)

    w = np.zeros(z.shape[1])
    value, p = objective(w)
    for _ in range(iterations):
        residual = p.copy()
        residual[picked] -= 1.0
        grad = z.T @ residual + 2 * penalty * w
        means = np.add.reduceat(p[:, None] * z, starts)  # (decisions, k): each decision's expected features
        hessian = z.T @ (p[:, None] * z) - means.T @ means + 2 * penalty * np.eye(len(w))
        step = np.linalg.solve(hessian, grad)
        rate = 1.0
        while True:  # backtracking: Newton's full step may overshoot far from the optimum
            trial, (trial_value, trial_p) = w - rate * step, objective(w - rate * step)
            if trial_value <= value or rate < 1e-8:
                break
            rate /= 2
        w, value, p = trial, trial_value, trial_p
        if np.abs(rate * step).max() < 1e-9:
            break
    return w / scale
