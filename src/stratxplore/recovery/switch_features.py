"""What the learned switch reads at a step: only what the agent knows then (not the paper's; DESIGN section 7).

The planner's view of this step (its candidates' confidences and action scores, its stop probability, the entropy
of its choice, its scores of far frontiers), where the agent is in the episode (steps, metres walked against the
instruction's words, revisits, the size of its map) and the trend of these over the episode (the confidence before,
its lowest so far, the stop probability it already passed). A planner that gives no stop probability or no scores
over its map leaves those features at 0. numpy and the standard library only.
"""

from dataclasses import dataclass, field

import numpy as np

from .action_memory import ActionMemory

FEATURES = ("max S_conf", "max S_conf unvisited", "S_conf margin", "mean S_conf", "top action score",
            "action entropy", "stop probability", "max stop probability before", "step", "metres walked",
            "metres per instruction word", "instruction words", "landmarks", "candidates", "unvisited candidates",
            "frontiers", "visited", "revisits", "best far frontier score", "planner score on candidates",
            "max S_conf before", "lowest max S_conf before", "mean max S_conf last 3", "S_conf of this node",
            "explorations", "steps since exploration")


@dataclass
class SwitchHistory:
    """One episode's trend, updated at every step the module observes."""

    words: int = 0  # the instruction's length in words
    landmarks: int = 0  # its landmark entities
    metres: float = 0.0  # walked so far along known edges
    node: str | None = None  # where the agent stood at the last step observed
    seen: set[str] = field(default_factory=set)  # viewpoints stood on
    revisits: int = 0
    confidence: list[float] = field(default_factory=list)  # the largest S_conf of each step observed
    stop: list[float] = field(default_factory=list)  # the stop probability of each step observed

    def update(self, memory: ActionMemory, node: str, confidences, stop_probability: float | None) -> None:
        """The step just observed (``memory`` holds it already)."""
        if self.node is not None and node != self.node:
            self.metres += memory.shortest_paths(self.node)[0].get(node, 0.0)
        self.revisits += node in self.seen
        self.seen.add(node)
        self.node = node
        self.confidence.append(float(np.max(confidences)) if len(confidences) else 0.0)
        self.stop.append(0.0 if stop_probability is None else float(stop_probability))


def switch_features(history: SwitchHistory, memory: ActionMemory, inp, explorations: int,
                    last_exploration: int | None) -> np.ndarray:
    """``FEATURES`` at the step ``inp`` (a ``StepInput``), just observed (``history`` and ``memory`` hold it)."""
    conf = np.asarray(inp.confidences, dtype=float)
    scores = np.asarray(inp.action_scores, dtype=float)
    scores = scores / scores.sum() if scores.sum() > 0 else np.full(len(scores), 1.0 / max(len(scores), 1))
    unvisited = np.array([not memory.nodes[c].visited for c in inp.candidates], dtype=bool)
    ordered = np.sort(conf)[::-1]
    entropy = -float(np.sum(scores * np.log(np.clip(scores, 1e-12, None))))
    entropy /= np.log(len(scores)) if len(scores) > 1 else 1.0
    far = candidates_score = 0.0
    if inp.frontier_scores is not None:
        near = set(inp.candidates)
        far = max((inp.frontier_scores.get(v, 0.0) for v in memory.frontiers() if v not in near), default=0.0)
        candidates_score = sum(inp.frontier_scores.get(v, 0.0) for v in near)
    before = history.confidence[:-1]
    t = len(history.confidence) - 1
    return np.array([
        ordered[0] if len(conf) else 0.0, conf[unvisited].max() if unvisited.any() else 0.0,
        ordered[0] - ordered[1] if len(conf) > 1 else (ordered[0] if len(conf) else 0.0),
        conf.mean() if len(conf) else 0.0, scores.max() if len(scores) else 0.0, entropy,
        history.stop[-1], max(history.stop[:-1], default=0.0), t, history.metres,
        history.metres / max(history.words, 1), history.words, history.landmarks, len(conf), int(unvisited.sum()),
        len(memory.frontiers()), len(history.seen), history.revisits, far, candidates_score,
        before[-1] if before else 1.0, min(before, default=1.0), float(np.mean(history.confidence[-3:])),
        memory.nodes[inp.node].confidence if t else 1.0, explorations,
        t - last_exploration if last_exploration is not None else t + 1], dtype=float)
