"""Fitting the learned switch on forks (``experiments.forks``) and judging it as a detector.

Two kinds are compared by a cross-validation grouped by house (no house in both the fit and the check):
gradient-boosted regression trees (scikit-learn's ``HistGradientBoostingRegressor``) and a ridge regression, each
predicting exploring's gain in success; the measure is what the forks say a switch that fires at its top share of
rows would gain, and the AUC of its score for "exploring wins". The one kept is exported to the numpy-only
``recovery.learned_switch.LearnedSwitch``.
"""

from collections.abc import Mapping, Sequence

import numpy as np

from ..recovery.learned_switch import LearnedSwitch, Tree
from ..recovery.switch_features import FEATURES
from .confidence_study import roc_auc
from .forks import Forks

KINDS = ("trees", "linear")
# Small, slow trees: the gain is a weak signal, and larger ones (300 rounds of 15 leaves) overfit it in the
# cross-validation over houses.
TREES = {"max_iter": 200, "learning_rate": 0.03, "max_leaf_nodes": 7, "min_samples_leaf": 400,
         "l2_regularization": 1.0}


def fit_trees(x: np.ndarray, y: np.ndarray, seed: int = 0, params: Mapping = TREES) -> LearnedSwitch:
    from sklearn.ensemble import HistGradientBoostingRegressor

    model = HistGradientBoostingRegressor(**params, random_state=seed, early_stopping=False).fit(x, y)
    trees = []
    for (predictor,) in model._predictors:  # one tree per boosting round (a regression has one output)
        nodes = predictor.nodes
        leaf = nodes["is_leaf"].astype(bool)
        trees.append(Tree(np.where(leaf, -1, nodes["feature_idx"]).astype(int), nodes["num_threshold"].astype(float),
                          np.where(leaf, 0, nodes["left"]).astype(int), np.where(leaf, 0, nodes["right"]).astype(int),
                          nodes["value"].astype(float)))
    return LearnedSwitch("trees", float(np.ravel(model._baseline_prediction)[0]), tuple(trees))


def fit_linear(x: np.ndarray, y: np.ndarray, ridge: float = 1.0) -> LearnedSwitch:
    mean, scale = x.mean(0), x.std(0)
    scale = np.where(scale > 1e-9, scale, 1.0)
    z = (x - mean) / scale
    weights = np.linalg.solve(z.T @ z + ridge * np.eye(z.shape[1]), z.T @ (y - y.mean()))
    return LearnedSwitch("linear", float(y.mean()), mean=mean, scale=scale, weights=weights)


def fit(kind: str, forks: Forks, seed: int = 0) -> LearnedSwitch:
    """The switch of ``kind`` fit on the forks that explored (elsewhere exploring is not possible)."""
    rows = forks.select(forks.explored & (forks.rank == 0))
    if not len(rows):
        raise ValueError("no fork explored: nothing to fit the switch on")
    x, y = rows.features, rows.gain
    return fit_trees(x, y, seed) if kind == "trees" else fit_linear(x, y)


def fork_scores(gain: np.ndarray, predicted: np.ndarray, shares: Sequence[float] = (0.05, 0.1, 0.2, 0.3)) -> dict:
    """What firing at the rows of the top ``share`` of ``predicted`` would do, by the forks: the mean realised gain
    there, and the AUC of ``predicted`` for "exploring wins" (gain +1) and for "exploring loses" (-1)."""
    order = np.argsort(-predicted, kind="stable")
    out = {"auc_wins": roc_auc(predicted, gain > 0), "auc_loses": roc_auc(-predicted, gain < 0)}
    for share in shares:
        top = order[:max(1, int(round(share * len(order))))]
        out[f"gain_at_{share:g}"] = float(gain[top].mean())
    return out


def cross_validate(forks: Forks, scans: np.ndarray, kinds: Sequence[str] = KINDS, folds: int = 5,
                   seed: int = 0) -> dict:
    """``fork_scores`` of each kind over ``folds`` folds of houses (``scans``: each fork's house), pooled."""
    keep = forks.explored & (forks.rank == 0)
    rows, scans = forks.select(keep), scans[keep]
    houses = np.unique(scans)
    fold_of = dict(zip(np.random.default_rng(seed).permutation(houses), np.arange(len(houses)) % folds))
    fold = np.array([fold_of[s] for s in scans])
    out = {}
    for kind in kinds:
        predicted = np.zeros(len(rows))
        for k in range(folds):
            held = fold == k
            model = fit(kind, rows.select(~held), seed)
            predicted[held] = model.gain(rows.features[held])
        out[kind] = fork_scores(rows.gain, predicted)
    return out


def detector(score: np.ndarray, off: np.ndarray, threshold: float | None, episodes: np.ndarray | None = None,
             steps: np.ndarray | None = None, fires: np.ndarray | None = None) -> dict:
    """``score`` (high: off course) as a detector of ``off`` over all steps: ROC AUC, precision and recall where it
    is above ``threshold`` (or where ``fires``, a switch's own test), and, given each step's episode and step, how
    many steps after an episode first went off course the detector first fired there (the mean over the episodes it
    caught)."""
    fires = score > threshold if fires is None else np.asarray(fires, dtype=bool)
    auc = roc_auc(score, off)
    # None where a figure is not defined (it never fired; no step was off course): JSON has no NaN.
    out = {"auc": None if np.isnan(auc) else auc, "fired_pct": 100 * float(fires.mean()),
           "precision": float(off[fires].mean()) if fires.any() else None,
           "recall": float(fires[off].mean()) if off.any() else None, "steps": int(len(score))}
    if episodes is not None and steps is not None:
        late = []
        for e in np.unique(episodes):
            at = episodes == e
            went, caught = steps[at & off], steps[at & off & fires]
            if len(caught):
                late.append(int(caught.min() - went.min()))
        out["steps_late"] = float(np.mean(late)) if late else None
    return out


def feature_table(forks: Forks) -> list[dict]:
    """Each feature's mean where exploring won, lost and did not matter (the forks that explored)."""
    rows = forks.select(forks.explored & (forks.rank == 0))
    return [{"feature": name, **{label: float(rows.features[rows.gain == g, i].mean()) if (rows.gain == g).any()
                                 else float("nan") for label, g in (("wins", 1), ("same", 0), ("loses", -1))}}
            for i, name in enumerate(FEATURES)]


# The frontier choice learned from forks to the top-k frontiers ("this frontier beats the others"; issue's item 1).
def fork_frontier_decisions(forks: Forks) -> tuple[list[tuple[np.ndarray, int]], np.ndarray]:
    """Every forked state with two or more frontiers explored, as a frontier choice: the explored frontiers'
    features (``LEARNED_FEATURES``, from the forks' ``FRONTIER_FIELDS``), best S first, and the one whose fork
    ended best (success, then the least final distance to the goal; of equals the better S); with each state's
    episode id."""
    from ..recovery.frontier_scorer import PLANNER_FLOOR
    from .forks import FRONTIER_FIELDS

    col = {name: FRONTIER_FIELDS.index(name) for name in FRONTIER_FIELDS}
    explored = np.flatnonzero(forks.explored)
    states: dict[tuple[str, int], list[int]] = {}
    for i in explored[np.lexsort((forks.rank[explored], forks.step[explored], forks.instr_id[explored]))]:
        states.setdefault((str(forks.instr_id[i]), int(forks.step[i])), []).append(int(i))
    decisions, ids = [], []
    for (iid, _), rows in states.items():
        if len(rows) < 2:
            continue
        f = forks.frontier[rows]
        x = np.stack([f[:, col["action"]], f[:, col["recency"]], np.log(np.maximum(f[:, col["novelty"]], 1.0)),
                      f[:, col["alignment"]], f[:, col["probability"]], np.log1p(f[:, col["distance"]]),
                      f[:, col["confidence"]], np.log(np.maximum(f[:, col["planner"]], PLANNER_FLOOR))], axis=1)
        best = max(range(len(rows)), key=lambda k: (forks.explore_success[rows[k]], -forks.explore_distance[rows[k]]))
        decisions.append((x, best))
        ids.append(iid)
    return decisions, np.array(ids, dtype=str)


def frontier_pick_rates(decisions: Sequence[tuple[np.ndarray, int]], weights: np.ndarray) -> dict:
    """How often the best-S frontier and the learned score pick the fork that ended best."""
    if not decisions:
        return {"decisions": 0, "score": None, "learned": None}
    return {"decisions": len(decisions), "score": float(np.mean([best == 0 for _, best in decisions])),
            "learned": float(np.mean([int(np.argmax(x @ weights)) == best for x, best in decisions]))}
