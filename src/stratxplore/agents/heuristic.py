"""A training-free, language-grounded policy: head for the next landmark of the instruction, keep going ahead.

Each candidate is scored by ``landmark_weight * cos(view feature of its direction, next landmark not yet reached)
+ forward_weight * cos(rel_heading)``; the action scores are a softmax of that over ``temperature``. (Keeping the
heading is a strong prior on R2R: after the first move it ranks the reference's next node first with an AUC of 0.84.)
A landmark counts as reached once the agent has moved toward a direction whose cosine with it was at least
``reach_similarity``; the policy stops when every landmark is reached or after ``expected_moves`` moves.

The recovery confidence of a candidate is a logistic function of (landmark cosine, cos(rel_heading), fraction of
landmarks reached, moves / expected_moves), calibrated by ``calibrate`` on the policy's own rollouts on R2R train
against the paper's target ``1 - d_c / d_max`` (d_c: the candidate's distance to the nearest reference node).
"""

import random
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType

import numpy as np

from ..data.r2r import Episode
from ..env.batch import BatchEnv, Observation
from ..env.graph import NavGraph
from ..features.provider import ObjectObservations
from ..recovery.targets import confidence_targets
from .policy import PolicyOutput

# The switch heuristic+recovery runs on each task unless told otherwise (RecoveryConfig fields; the rest are the
# paper's), chosen on that task's val_seen by `stratxplore study calibrate [--dataset r4r]` without a
# checkpoint, over 114 switches (results/recovery_calibration_heuristic*/). R2R: explore only where every candidate
# has been visited (a dead end, a loop), to the paper's best S; val_seen SR 21.65 -> 23.11, val_unseen 17.58 ->
# 17.97. Every threshold that reads this policy's own confidence loses SR there (the paper's, 0.5 over every
# candidate: 21.65 -> 16.55): the confidence is mostly a timer of its moves, and the switch then fires in 95% of
# episodes. R4R: the paper's test (every candidate below 0.5), to the nearest frontier; val_seen SR 10.14 -> 18.55
# (SPL 5.68 -> 3.78), val_unseen (1,000) 8.90 -> 17.20. The policy stops after the five moves of an R2R path and
# R4R's paths have eleven: the explorations mostly lengthen its walk (TL 8.9 -> 13.8 m on val_seen).
HEURISTIC_SWITCH = MappingProxyType({
    "r2r": MappingProxyType({"confidence_threshold": 0.0, "switch_candidates": "unvisited"}),
    "r4r": MappingProxyType({"confidence_threshold": 0.5, "frontier_choice": "nearest"}),
})


@dataclass(frozen=True)
class HeuristicConfig:
    temperature: float = 0.25
    landmark_weight: float = 1.0
    forward_weight: float = 1.0
    reach_similarity: float = 0.6
    expected_moves: int = 5  # calibrate() sets it to the mean reference length of its sample
    calibration: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)  # weights of the 4 features, then the bias


@dataclass
class _Progress:
    entities: np.ndarray  # (m, D)
    next: int = 0  # index of the next landmark not yet reached
    visited: set[str] = field(default_factory=set)
    aimed: tuple[str, float] | None = None  # the candidate recommended last, and its cosine


class LandmarkPolicy:
    name = "heuristic"
    episode_fields = ("_progress",)  # per instr_id (``agents.base.save_episode``)

    def __init__(self, observations: ObjectObservations, config: HeuristicConfig = HeuristicConfig()):
        self.obs, self.config = observations, config
        self._progress: dict[str, _Progress] = {}

    def reset(self, observations: Sequence[Observation]) -> None:
        self._progress = {o.instr_id: _Progress(self.obs.entities(o.episode.instruction)[1]) for o in observations}

    def evaluate(self, observations: Sequence[Observation]) -> list[PolicyOutput]:
        return [self._evaluate(o) for o in observations]

    def cosines(self, o: Observation, landmark: np.ndarray) -> np.ndarray:
        """Cosine between each candidate direction's view feature and a landmark (0 where nothing is seen)."""
        views = self.obs.views(o.scan, o.viewpoint)[[c.view_index for c in o.candidates], :-1]
        norms = np.linalg.norm(views, axis=1) * max(float(np.linalg.norm(landmark)), 1e-12)
        return np.divide(views @ landmark, norms, out=np.zeros(len(views)), where=norms > 0)

    def features(self, o: Observation) -> np.ndarray:
        """(n_candidates, 4): landmark cosine, cos(rel_heading), landmarks reached, moves / expected_moves."""
        p, n = self._progress[o.instr_id], len(o.candidates)
        remaining = p.next < len(p.entities)
        cos = self.cosines(o, p.entities[p.next]) if remaining else np.zeros(n)
        reached = p.next / len(p.entities) if len(p.entities) else 1.0
        forward = np.array([np.cos(c.rel_heading) for c in o.candidates])
        return np.stack([cos, forward, np.full(n, reached), np.full(n, o.step / self.config.expected_moves)], 1)

    def _evaluate(self, o: Observation) -> PolicyOutput:
        cfg, p = self.config, self._progress[o.instr_id]
        if p.aimed is not None and p.aimed[0] == o.viewpoint and p.aimed[1] >= cfg.reach_similarity:
            p.next += 1
        p.visited.add(o.viewpoint)
        if not o.candidates:
            return PolicyOutput(np.zeros(0), np.zeros(0), True)
        x = self.features(o)
        logits = (cfg.landmark_weight * x[:, 0] + cfg.forward_weight * x[:, 1]) / cfg.temperature
        fresh = np.array([c.viewpoint_id not in p.visited for c in o.candidates])
        if fresh.any():
            logits = np.where(fresh, logits, -np.inf)
        scores = _softmax(logits)
        best = int(np.argmax(scores))
        p.aimed = (o.candidates[best].viewpoint_id, float(x[best, 0]))
        w = np.asarray(cfg.calibration)
        confidences = 1.0 / (1.0 + np.exp(-(x @ w[:-1] + w[-1])))
        stop = (len(p.entities) > 0 and p.next >= len(p.entities)) or o.step >= cfg.expected_moves
        return PolicyOutput(scores, confidences, stop)


def _softmax(x: np.ndarray) -> np.ndarray:
    z = np.exp(x - np.max(x))
    return z / z.sum()


def calibrate(observations: ObjectObservations, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
              config: HeuristicConfig = HeuristicConfig(), samples: int = 1000, seed: int = 0) -> HeuristicConfig:
    """Set ``expected_moves`` to the mean reference length of ``samples`` episodes, then fit the confidence by
    logistic regression with the soft targets ``1 - d_c / 3 m`` on the candidates the policy meets on its own
    rollouts of them (so off-track states are in the data, as when the switch has to fire)."""
    picked = random.Random(seed).sample(list(episodes), min(samples, len(episodes)))
    expected = max(1, round(float(np.mean([len(ep.path) - 1 for ep in picked]))))
    config = replace(config, expected_moves=expected)
    policy = LandmarkPolicy(observations, config)
    env = BatchEnv(graphs)
    xs, ys = [], []
    for start in range(0, len(picked), 64):
        batch = picked[start:start + 64]
        obs = env.reset(batch)
        policy.reset(obs)
        refs = {ep.instr_id: [graphs[ep.scan].node(v) for v in ep.path] for ep in batch}
        while not env.done:
            outputs = policy.evaluate(obs)
            actions = []
            for o, out in zip(obs, outputs):
                if o.done or out.stop or not o.candidates:
                    actions.append(None)
                    continue
                d = graphs[o.scan].distances[[c.ix for c in o.candidates]][:, refs[o.instr_id]].min(axis=1)
                xs.append(policy.features(o))
                ys.append(confidence_targets(d))
                actions.append(o.candidates[int(np.argmax(out.action_scores))].viewpoint_id)
            obs = env.step(actions)
    weights = _logistic_fit(np.concatenate(xs), np.concatenate(ys))
    return replace(config, calibration=tuple(weights))


def _logistic_fit(x: np.ndarray, y: np.ndarray, iterations: int = 50) -> list[float]:
    """Newton's method for min BCE(sigmoid(x w + b), y), y in [0, 1]; returns [w..., b]."""
    X = np.concatenate([x, np.ones((len(x), 1))], 1)
    w = np.zeros(X.shape[1])
    for _ in range(iterations):
        p = 1 / (1 + np.exp(-X @ w))
        hess = (X * (p * (1 - p))[:, None]).T @ X + 1e-9 * np.eye(X.shape[1])
        step = np.linalg.solve(hess, X.T @ (p - y))
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return [float(v) for v in w]
