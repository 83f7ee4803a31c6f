"""The planner interface of the recovery module: per step, action scores over the candidates, a recovery
confidence per candidate, and whether to stop. ``PolicyAgent`` acts on a policy greedily (exploit only)."""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..env.batch import Observation


@dataclass(frozen=True)
class PolicyOutput:
    action_scores: np.ndarray  # (n_candidates,) non-negative, summing to 1
    confidences: np.ndarray  # (n_candidates,) S_conf in [0, 1]
    stop: bool
    choice: str | list[str] | None = None  # the policy's own move when it is not its best candidate
    # (a planner over the whole graph may pick a frontier further away: a route to walk)
    node_scores: Mapping[str, float] | None = None  # a planner over the whole graph: its probability of each node
    # of its map, far frontiers included (``frontier_choice="planner"`` explores the one it rates highest)
    stop_probability: float | None = None  # its probability of stopping here, where it has one

    def action(self, observation: Observation):
        """What the policy wants done: None to stop, else a viewpoint or a route."""
        if self.stop or not observation.candidates:
            return None
        if self.choice is not None:
            return self.choice
        return observation.candidates[int(np.argmax(self.action_scores))].viewpoint_id


class Policy(Protocol):
    name: str

    def reset(self, observations: Sequence[Observation]) -> None: ...

    def evaluate(self, observations: Sequence[Observation]) -> list[PolicyOutput]: ...


class PolicyAgent:
    """Takes the policy's best candidate, or stops when it says so."""

    episode_fields = ()  # all in the policy

    def __init__(self, policy: Policy):
        self.policy, self.name = policy, policy.name

    def reset(self, observations: Sequence[Observation]) -> None:
        self.policy.reset(observations)

    def act(self, observations: Sequence[Observation]) -> list[str | None]:
        outputs = self.policy.evaluate(observations)
        return [None if o.done else out.action(o) for o, out in zip(observations, outputs)]
