"""The explore/exploit switch and the recovery module that other planners wrap around themselves.

Any policy that, per step, gives action scores over its candidates and a recovery confidence per candidate can use
it: hand each step to ``RecoveryModule.step``; when it returns ``explore``, walk ``route`` (the known path to the
chosen frontier, one action); when it returns ``stop`` (only with a stop threshold), stop; otherwise act as the
policy wanted. Set ``StepInput.expected`` to where the agent's last move should have taken it: standing elsewhere,
it was relocated (a kidnapping), and the switch then reads its settings after a relocation, where they are set, or
first returns (``Decision.returns``) the way back there (``relocated_return_steps``).
"""

import zlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from .action_memory import ActionMemory
from .config import RecoveryConfig
from .frontier import FrontierSelection, select_frontier
from .frontier_scorer import learned_choice
from .relocation import Point, step_toward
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
    frontier_scores: Mapping[str, float] | None = None  # a planner over the whole graph: its score of each node
    # now, far frontiers included (read by ``frontier_choice="planner"`` and ``"learned"``)
    stop_probability: float | None = None  # the planner's probability of stopping here (``stop_threshold``)
    expected: str | None = None  # where the last move should have taken it (None: unknown, as at the start)
    candidate_points: Sequence[Point] | None = None  # each candidate's position (``relocated_return_steps``)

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
    returns: bool = False  # relocated, it walks ``route`` on its way back (``relocated_return_steps``)


class RecoveryModule:
    """One episode's memories and switch. ``entities``: (m, D) landmark embeddings of the instruction.

    ``oracle``, for upper bounds in studies: given the candidate frontiers (best first), it names the target instead
    of the scores (e.g. the one closest to the goal)."""

    def __init__(self, entities: np.ndarray, dim: int, config: RecoveryConfig = RecoveryConfig(),
                 oracle: Callable[[list[str]], str] | None = None):
        self.config, self.entities = config, np.asarray(entities, dtype=float).reshape(-1, dim)
        self.oracle = oracle
        self.memory = ActionMemory(dim)
        self.scene = SceneObjectMemory(dim, config.novelty_gate, config.novelty_cap)
        self.t, self.start = 0, None
        self.explorations = 0
        self.last_exploration: int | None = None  # the step of the latest exploration
        self.relocated = False  # since a step with ``StepInput.relocated``: ``config`` is then its after_relocation()
        self.points: dict[str, Point] = {}  # every candidate's position seen so far
        self.home: str | None = None  # on the way back to it after a relocation
        self.walked_home: list[str] = []  # the nodes stood on since the relocation, on the way back

    def step(self, inp: StepInput) -> Decision:
        if self.start is None:
            self.start = inp.node
        self.memory.observe(self.t, inp.node, inp.candidates, inp.action_scores, inp.lengths, inp.knowledge,
                            inp.candidate_knowledge, inp.confidences)
        if inp.knowledge is not None:
            self.scene.update(inp.knowledge)
        if inp.candidate_points is not None and self.config.relocated_return_steps:
            self.points.update(zip(inp.candidates, map(tuple, inp.candidate_points)))
        if (inp.relocated and not self.relocated and self.home is None and self.config.relocated_return_steps
                and should_explore(self._tested(inp), self.config.relocated_return_threshold)):
            self.home, self.walked_home = inp.expected, []
        if self.home is not None:
            back = self._way_back(inp)
            if back:
                self.t += 1
                return Decision(False, back, returns=True)
        if (inp.relocated and not self.relocated) or self.home is not None:  # not back: lost, and it knows
            self.relocated, self.config, self.home = True, self.config.after_relocation(), None
        decision = Decision(False)
        fires = self._may_explore() and should_explore(self._tested(inp), self.config.confidence_threshold)
        if fires and self._stops(inp):
            decision = Decision(False, stop=True)
        elif fires and (self.config.relocated_explores or not self.relocated):
            selection = self._choose(select_frontier(self.memory, self.scene, self.entities, self.t, self.start,
                                                     inp.node, self.config, inp.frontier_scores), inp)
            # No frontier left: nothing to explore, the planner acts.
            decision = Decision(selection.target is not None, selection.path[1:], selection)
            if decision.explore:
                self.explorations += 1
                self.last_exploration = self.t
        self.t += 1
        return decision

    def _choose(self, selection: FrontierSelection, inp: StepInput) -> FrontierSelection:
        """The scores' target, or another choice among the same frontiers (ablations and bounds)."""
        nodes, here = [f.node for f in selection.ranked], inp.node
        if not nodes or (self.oracle is None and self.config.frontier_choice == "score"):
            return selection
        if self.oracle is not None:
            target = self.oracle(nodes)
        elif self.config.frontier_choice == "random":
            rng = np.random.default_rng([self.config.seed, zlib.crc32(self.start.encode()), self.t])
            target = nodes[int(rng.integers(len(nodes)))]
        elif self.config.frontier_choice == "learned":
            if self.config.frontier_weights is None:
                raise ValueError("frontier_choice='learned' needs frontier_weights (`stratxplore study recovery "
                                 "--calibrate --frontier-choice learned` fits them and saves them with the switch)")
            target = nodes[learned_choice(selection.ranked, self.config.frontier_weights)]
        elif self.config.frontier_choice in ("confidence", "planner"):  # the largest field; ties: the scores' order
            if self.config.frontier_choice == "planner" and inp.frontier_scores is None:
                raise ValueError("frontier_choice='planner' needs a planner that scores its whole map "
                                 "(StepInput.frontier_scores); this one gives only its candidates' scores")
            target = nodes[int(np.argmax([getattr(f, self.config.frontier_choice) for f in selection.ranked]))]
        else:  # nearest: the fewest metres along the known graph (selection measured them); ties: the scores' order
            target = nodes[int(np.argmin([f.distance for f in selection.ranked]))]
        return replace(selection, target=target, path=self.memory.path(here, target))

    def _way_back(self, inp: StepInput) -> list[str]:
        """The next leg home (``self.home``): its known route, the current node excluded, and then home is
        reached; else one move toward it in a straight line, while moves are left; [] where there is none."""
        self.walked_home.append(inp.node)
        try:
            route = self.memory.path(inp.node, self.home)[1:]
            self.home = None  # back there with the next action
            return route
        except ValueError:  # cut off from the part of the map the agent came from
            pass
        if len(self.walked_home) > self.config.relocated_return_steps or self.home not in self.points:
            return []
        step = step_toward(inp.candidates, self.points, self.points[self.home], avoid=self.walked_home)
        return [] if step is None else [step]

    def _stops(self, inp: StepInput) -> bool:
        threshold = self.config.stop_threshold
        return threshold is not None and inp.stop_probability is not None and inp.stop_probability >= threshold

    def _may_explore(self) -> bool:
        cap, cooldown = self.config.max_explorations, self.config.cooldown
        if cap is not None and self.explorations >= cap:
            return False
        return self.last_exploration is None or self.t - self.last_exploration > cooldown

    def _tested(self, inp: StepInput) -> list[float]:
        """The confidences the all-below test reads: every candidate's, or only those not visited yet (a visited
        candidate cannot be taken again, so its confidence says nothing about the way on)."""
        if self.config.switch_candidates == "all":
            return list(inp.confidences)
        nodes = self.memory.nodes
        return [c for v, c in zip(inp.candidates, inp.confidences) if not nodes[v].visited]
