"""The learned switch (not the paper's; DESIGN section 7): a model of how much exploring now raises the chance of
success over going on with the planner, read from ``switch_features.FEATURES``; the switch fires where that gain is
above ``RecoveryConfig.gain_threshold``.

It is fit on forked episodes (``experiments.forks``: at the agent's own states, one fork explores, the other goes
on) by gradient-boosted regression trees, and kept in its checkpoint's settings file (``default.settings.json``,
section ``switch``, with the settings it was chosen to run with, whether or not it is the switch in use): each
tree as arrays of split feature, threshold, children and leaf value, evaluated here with
numpy, so the recovery module needs no learning library. A linear model is the other kind the file may hold (the
baseline it was measured against).
"""

import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.errors import DataError
from ..data.io import read_beside, read_provenance, settings_file, write_beside
from .config import RecoveryConfig
from .switch_features import FEATURES

# The RecoveryConfig fields ``study switch`` chooses with the model: where it fires, where it goes then, and the stop
# rule (off unless its grid crosses the stop rule, ``--stop-thresholds``).
OPERATING_FIELDS = ("gain_threshold", "max_explorations", "frontier_choice", "frontier_weights", "stop_threshold")


@dataclass(frozen=True)
class Tree:
    """A regression tree: node i splits on ``feature[i]`` at ``threshold[i]`` (<= goes to ``left[i]``, else to
    ``right[i]``) or, where ``feature[i]`` is -1, is a leaf worth ``value[i]``."""

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    value: np.ndarray

    def predict(self, x: np.ndarray) -> np.ndarray:
        at = np.zeros(len(x), dtype=int)
        rows = np.arange(len(x))
        for _ in range(len(self.feature)):  # a path is at most as long as the tree
            split = self.feature[at] >= 0
            if not split.any():
                break
            r, a = rows[split], at[split]
            go_left = x[r, self.feature[a]] <= self.threshold[a]
            at[split] = np.where(go_left, self.left[a], self.right[a])
        return self.value[at]


@dataclass(frozen=True)
class LearnedSwitch:
    """``kind`` "trees": ``base`` plus the sum of the trees' leaves; "linear": ``base`` plus ``weights`` times the
    features standardised by ``mean`` and ``scale``."""

    kind: str
    base: float
    trees: tuple[Tree, ...] = ()
    mean: np.ndarray | None = None
    scale: np.ndarray | None = None
    weights: np.ndarray | None = None

    def gain(self, features: np.ndarray) -> np.ndarray:
        """The predicted gain of exploring now, per row of ``features`` (n, len(FEATURES)), or one for one row."""
        x = np.asarray(features, dtype=float)
        one = x.ndim == 1
        x = x.reshape(-1, len(FEATURES))
        if self.kind == "trees":
            out = self.base + sum((t.predict(x) for t in self.trees), np.zeros(len(x)))
        else:
            out = self.base + ((x - self.mean) / self.scale) @ self.weights
        return out[0] if one else out

    def to_json(self) -> dict:
        if self.kind == "trees":
            return {"kind": "trees", "features": list(FEATURES), "base": self.base, "trees": [
                {k: getattr(t, k).tolist() for k in ("feature", "threshold", "left", "right", "value")}
                for t in self.trees]}
        return {"kind": "linear", "features": list(FEATURES), "base": self.base, "mean": self.mean.tolist(),
                "scale": self.scale.tolist(), "weights": self.weights.tolist()}

    @classmethod
    def from_json(cls, payload: Mapping, where: str = "switch") -> "LearnedSwitch":
        """The model of a ``to_json`` payload, every field checked: a DataError naming ``where`` and the field."""
        def fail(problem):
            raise DataError(where, "switch", problem)

        if not isinstance(payload, Mapping):
            fail("not a learned switch (an object expected)")
        if payload.get("features") != list(FEATURES):
            fail(f"features must be exactly {list(FEATURES)} (this switch was fit on other features)")
        base = _finite(payload.get("base"), "base", fail, shape=())
        if payload.get("kind") == "trees":
            trees = payload.get("trees")
            if not isinstance(trees, list) or not trees:
                fail("trees must be a non-empty list")
            return cls("trees", float(base), tuple(_tree(t, f"trees[{i}]", fail) for i, t in enumerate(trees)))
        if payload.get("kind") == "linear":
            n = (len(FEATURES),)
            mean, scale, weights = (_finite(payload.get(k), k, fail, n) for k in ("mean", "scale", "weights"))
            if np.any(scale <= 0):
                fail("scale must be > 0 for every feature")
            return cls("linear", float(base), mean=mean, scale=scale, weights=weights)
        fail(f"kind must be 'trees' or 'linear', got {payload.get('kind')!r}")


def _finite(value, name: str, fail, shape: tuple) -> np.ndarray:
    if value is None:
        fail(f"{name} is missing")
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        fail(f"{name} must be numbers, got {value!r:.60}")
    if array.shape != shape and shape != (-1,):
        fail(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        fail(f"{name} must be finite numbers")
    return array


def _tree(t, name: str, fail) -> Tree:
    if not isinstance(t, Mapping):
        fail(f"{name} must be an object")
    arrays = {k: _finite(t.get(k), f"{name}.{k}", fail, (-1,)) for k in ("feature", "threshold", "left", "right",
                                                                        "value")}
    n = len(arrays["value"])
    if n == 0 or any(a.ndim != 1 or len(a) != n for a in arrays.values()):
        fail(f"{name}: feature, threshold, left, right and value must be lists of one equal, non-zero length")
    ints = {k: arrays[k].astype(int) for k in ("feature", "left", "right")}
    if any(np.any(arrays[k] != ints[k]) for k in ints):
        fail(f"{name}: feature, left and right must be whole numbers")
    split = ints["feature"] >= 0
    if np.any(ints["feature"] >= len(FEATURES)) or np.any(ints["feature"] < -1):
        fail(f"{name}.feature must be -1 (a leaf) or a feature index below {len(FEATURES)}")
    index = np.arange(n)
    for side in ("left", "right"):  # children come after their parent: every descent ends at a leaf
        if np.any(split & ((ints[side] <= index) | (ints[side] >= n))):
            fail(f"{name}.{side} must name a later node of the tree for every split")
    return Tree(ints["feature"], arrays["threshold"], ints["left"], ints["right"], arrays["value"])


def save_learned_switch(checkpoint: str | os.PathLike, model: LearnedSwitch, operating_point: Mapping | None = None,
                        **provenance) -> Path:
    """Write ``model`` beside ``checkpoint`` (atomically), with the settings it was chosen to run with
    (``operating_point``: OPERATING_FIELDS of a RecoveryConfig) and how it was fit."""
    point = {} if operating_point is None else {"operating_point": dict(operating_point)}
    return write_beside(checkpoint, "switch", model.to_json(), **point, **provenance)


def load_operating_point(checkpoint: str | os.PathLike | None) -> dict:
    """The settings the learned switch beside ``checkpoint`` was chosen to run with (OPERATING_FIELDS; {} when
    none were saved), checked as a RecoveryConfig checks them: a DataError naming the file where they are wrong."""
    point = read_provenance(checkpoint, "switch").get("operating_point", {})
    where = str(settings_file(checkpoint, "switch"))
    if not isinstance(point, Mapping) or set(point) - set(OPERATING_FIELDS):
        raise DataError(where, "switch", f"operating_point must be a mapping of {', '.join(OPERATING_FIELDS)}")
    try:
        RecoveryConfig(switch="learned", **point)
    except (TypeError, ValueError) as err:
        raise DataError(where, "switch", f"operating_point: {err}") from None
    # A switch saved before the point held the stop rule was chosen without it: it must not take the stop rule of
    # the paper's switch saved beside it.
    return {"stop_threshold": None, **point} if point else {}


def load_learned_frontier(checkpoint: str | os.PathLike | None) -> tuple[float, ...] | None:
    """The weights of the frontier choice learned with the switch beside ``checkpoint`` (from forks to the top
    frontiers; None where none was learned), checked as ``RecoveryConfig.frontier_weights``."""
    learned = read_provenance(checkpoint, "switch").get("learned_frontier")
    if learned is None:
        return None
    try:
        return RecoveryConfig(frontier_choice="learned", frontier_weights=learned["weights"]).frontier_weights
    except (TypeError, ValueError, KeyError) as err:
        raise DataError(str(settings_file(checkpoint, "switch")), "switch",
                        f"learned_frontier.weights: {err}") from None


def load_learned_switch(checkpoint: str | os.PathLike | None) -> LearnedSwitch | None:
    """The learned switch saved beside ``checkpoint`` (None when there is none), checked field by field."""
    payload = read_beside(checkpoint, "switch")
    return LearnedSwitch.from_json(payload, str(settings_file(checkpoint, "switch"))) if payload else None
