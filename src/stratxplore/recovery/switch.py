"""The explore/exploit switch and the recovery module that other planners wrap around themselves.

Any policy that, per step, gives action scores over its candidates and a recovery confidence per candidate can use
it: hand each step to ``RecoveryModule.step``; when it returns ``explore``, walk ``route`` (the known path to the
chosen frontier, one action); when it returns ``stop`` (only with a stop threshold), stop; otherwise act as the
policy wanted. What an agent does once it finds it was moved (a kidnapping) is a wrapper around this module, not
the paper's: ``relocation.Relocation``.
"""

import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .action_memory import ActionMemory
from .config import RecoveryConfig
from .frontier import FrontierSelection, select_frontier
from .frontier_scorer import learned_choice
from .learned_switch import LearnedSwitch
from .scene_memory import SceneObjectMemory
from .switch_features import SwitchHistory, switch_features

Point = tuple[float, float, float]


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
    frontier_scores: Mapping[str, float] | None = None  # a planner over the whole graph: its score of each node
    # now, far frontiers included (read by ``frontier_choice="planner"`` and ``"learned"``)
    stop_probability: float | None = None  # the planner's probability of stopping here (``stop_threshold``)
    # Read by ``relocation.Relocation`` only: where the last move should have taken the agent (None: unknown, as
    # at the start), and each candidate's position (for the way back).
    expected: str | None = None
    candidate_points: Sequence[Point] | None = None

    @property
    def relocated(self) -> bool:
        """The agent is not where its last move should have taken it: it was relocated."""
        return self.expected is not None and self.expected != self.node


@dataclass(frozen=True)
class Decision:
    explore: bool
    route: list[str] = field(default_factory=list)  # nodes to walk, the current one excluded; the target last
    selection: FrontierSelection | None = None
    stop: bool = False  # the switch fired and the planner would rather stop here (``stop_threshold``)
    returns: bool = False  # relocated, it walks ``route`` on its way back (``relocation.Relocation``)


class RecoveryModule:
    """One episode's memories and switch. ``entities``: (m, D) landmark embeddings of the instruction; ``words``:
    its length in words (read by the learned switch); ``learned``: the model of ``switch="learned"``.

    ``oracle``, for upper bounds in studies: given the candidate frontiers (best first), it names the target instead
    of the scores (e.g. the one closest to the goal). ``record``: keep the learned switch's features of every step
    decided (``features``, step -> vector), to fit one."""

    def __init__(self, entities: np.ndarray, dim: int, config: RecoveryConfig = RecoveryConfig(),
                 oracle: Callable[[list[str]], str] | None = None, words: int = 0,
                 learned: LearnedSwitch | None = None, record: bool = False):
        if config.switch == "learned" and learned is None:
            raise ValueError("switch='learned' needs the learned switch (`stratxplore study switch` fits it and "
                             "saves it in the checkpoint's settings file)")
        self.config, self.entities = config, np.asarray(entities, dtype=float).reshape(-1, dim)
        self.oracle, self.learned = oracle, learned
        self.memory = ActionMemory(dim)
        self.scene = SceneObjectMemory(dim, config.scores.novelty_gate, config.scores.novelty_cap)
        self.history = SwitchHistory(words=words, landmarks=len(self.entities))
        self.features: dict[int, np.ndarray] | None = {} if record else None
        self.t, self.start = 0, None
        self.explorations = 0
        self.last_exploration: int | None = None  # the step of the latest exploration
        self.forced: int | None = None  # explore at the next decision, to the frontier of this rank (forks)

    def step(self, inp: StepInput) -> Decision:
        self.observe(inp)
        return self.decide(inp)

    def observe(self, inp: StepInput) -> None:
        """Add the step to the memories."""
        if self.start is None:
            self.start = inp.node
        self.memory.observe(self.t, inp.node, inp.candidates, inp.action_scores, inp.lengths, inp.knowledge,
                            inp.candidate_knowledge, inp.confidences)
        if inp.knowledge is not None:
            self.scene.update(inp.knowledge)
        self.history.update(self.memory, inp.node, inp.confidences, inp.stop_probability)

    def force_exploration(self, rank: int = 0) -> None:
        """The next decision explores, whatever the switch says, to the frontier ranked ``rank`` by the scores
        (0: the best), where there is one: a fork of the episode (``experiments.forks``)."""
        self.forced = rank

    def decide(self, inp: StepInput, explore: bool = True) -> Decision:
        """The switch at the step just observed. ``explore`` False: where it fires and does not stop, the planner
        acts (``relocation.RelocationConfig.explores``)."""
        decision = Decision(False)
        forced, self.forced = self.forced, None
        fires = forced is not None or (self._may_explore() and self._fires(inp))
        if fires and forced is None and self._stops(inp):
            decision = Decision(False, stop=True)
        elif fires and explore:
            selection = self._choose(select_frontier(self.memory, self.scene, self.entities, self.t, self.start,
                                                     inp.node, self.config.scores, inp.frontier_scores), inp, forced)
            # No frontier left: nothing to explore, the planner acts.
            decision = Decision(selection.target is not None, selection.path[1:], selection)
            if decision.explore:
                self.explorations += 1
                self.last_exploration = self.t
        self.t += 1
        return decision

    def skip(self) -> None:
        """The step just observed passes without the switch (a wrapper acted on it)."""
        self.t += 1

    def _fires(self, inp: StepInput) -> bool:
        """The switch: the paper's threshold on the confidences, or the learned gain of exploring now."""
        if self.config.switch == "threshold" and self.features is None:
            return should_explore(self.tested(inp), self.config.confidence_threshold)
        x = switch_features(self.history, self.memory, inp, self.explorations, self.last_exploration)
        if self.features is not None:
            self.features[self.t] = x
        if self.config.switch == "threshold":
            return should_explore(self.tested(inp), self.config.confidence_threshold)
        return bool(self.learned.gain(x) > self.config.gain_threshold)

    def _choose(self, selection: FrontierSelection, inp: StepInput, rank: int | None = None) -> FrontierSelection:
        """The scores' target, or another choice among the same frontiers (ablations, bounds, forks)."""
        nodes, here = [f.node for f in selection.ranked], inp.node
        if rank is not None and self.oracle is None:
            if rank >= len(nodes):  # fewer frontiers than the fork asks for: nothing to explore
                return replace(selection, target=None, path=[])
            return replace(selection, target=nodes[rank], path=self.memory.path(here, nodes[rank]))
        if not nodes or (self.oracle is None and self.config.frontier_choice == "score"):
            return selection
        if self.oracle is not None:
            target = self.oracle(nodes)
        elif self.config.frontier_choice == "random":
            rng = np.random.default_rng([self.config.seed, zlib.crc32(self.start.encode()), self.t])
            target = nodes[int(rng.integers(len(nodes)))]
        elif self.config.frontier_choice == "learned":
            if self.config.frontier_weights is None:
                raise ValueError("frontier_choice='learned' needs frontier_weights (`stratxplore study calibrate "
                                 "--switch frontier_choice=learned` fits them and saves them with the switch)")
            target = nodes[learned_choice(selection.ranked, self.config.frontier_weights)]
        elif self.config.frontier_choice in ("confidence", "planner"):  # the largest field; ties: the scores' order
            if self.config.frontier_choice == "planner" and inp.frontier_scores is None:
                raise ValueError("frontier_choice='planner' needs a planner that scores its whole map "
                                 "(StepInput.frontier_scores); this one gives only its candidates' scores")
            target = nodes[int(np.argmax([getattr(f, self.config.frontier_choice) for f in selection.ranked]))]
        else:  # nearest: the fewest metres along the known graph (selection measured them); ties: the scores' order
            target = nodes[int(np.argmin([f.distance for f in selection.ranked]))]
        return replace(selection, target=target, path=self.memory.path(here, target))

    def _stops(self, inp: StepInput) -> bool:
        threshold = self.config.stop_threshold
        return threshold is not None and inp.stop_probability is not None and inp.stop_probability >= threshold

    def _may_explore(self) -> bool:
        cap, cooldown = self.config.max_explorations, self.config.cooldown
        if cap is not None and self.explorations >= cap:
            return False
        return self.last_exploration is None or self.t - self.last_exploration > cooldown

    def tested(self, inp: StepInput) -> list[float]:
        """The confidences the all-below test reads: every candidate's, or only those not visited yet (a visited
        candidate cannot be taken again, so its confidence says nothing about the way on)."""
        if self.config.switch_candidates == "all":
            return list(inp.confidences)
        nodes = self.memory.nodes
        return [c for v, c in zip(inp.candidates, inp.confidences) if not nodes[v].visited]
