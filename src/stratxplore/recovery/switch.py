"""The explore/exploit switch and the recovery module that other planners wrap around themselves.

Any policy that, per step, gives action scores over its candidates and a recovery confidence per candidate can use
it: hand each step to ``RecoveryModule.step``; when it returns ``explore``, walk ``route`` (the known path to the
chosen frontier, one action), otherwise act as the policy wanted.
"""

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .action_memory import ActionMemory
from .config import RecoveryConfig
from .frontier import FrontierSelection, select_frontier
from .scene_memory import SceneObjectMemory


def should_explore(confidences: Sequence[float], confidence_threshold: float = 0.5) -> bool:
    """Explore when S_conf < c_thresh for every candidate (vacuously so when there is no candidate)."""
    return bool(np.all(np.asarray(confidences, dtype=float) < confidence_threshold))


@dataclass(frozen=True)
class StepInput:
    """What a planner provides at each step."""

    node: str
    candidates: Sequence[str]
    action_scores: Sequence[float]  # non-negative, any scale: normalised over the candidates
    confidences: Sequence[float]  # S_conf per candidate
    lengths: Sequence[float] | None = None  # metres to each candidate (1 each when unknown)
    knowledge: np.ndarray | None = None  # (D,) the current viewpoint's knowledge vector
    candidate_knowledge: np.ndarray | None = None  # (n, D) the direction knowledge toward each candidate


@dataclass(frozen=True)
class Decision:
    explore: bool
    route: list[str] = field(default_factory=list)  # nodes to walk, the current one excluded; the target last
    selection: FrontierSelection | None = None


class RecoveryModule:
    """One episode's memories and switch. ``entities``: (m, D) landmark embeddings of the instruction."""

    def __init__(self, entities: np.ndarray, dim: int, config: RecoveryConfig = RecoveryConfig()):
        self.config, self.entities = config, np.asarray(entities, dtype=float).reshape(-1, dim)
        self.memory = ActionMemory(dim)
        self.scene = SceneObjectMemory(dim, config.novelty_gate, config.novelty_cap)
        self.t, self.start = 0, None
        self.explorations = 0

    def step(self, inp: StepInput) -> Decision:
        if self.start is None:
            self.start = inp.node
        self.memory.observe(self.t, inp.node, inp.candidates, inp.action_scores, inp.lengths, inp.knowledge,
                            inp.candidate_knowledge)
        if inp.knowledge is not None:
            self.scene.update(inp.knowledge)
        decision = Decision(False)
        if should_explore(inp.confidences, self.config.confidence_threshold):
            selection = select_frontier(self.memory, self.scene, self.entities, self.t, self.start, inp.node,
                                        self.config)
            # No frontier left: nothing to explore, the planner acts.
            decision = Decision(selection.target is not None, selection.path[1:], selection)
            self.explorations += decision.explore
        self.t += 1
        return decision
