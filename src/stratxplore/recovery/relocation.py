"""What an agent does once it finds it was moved (a kidnapping); not the paper's. A wrapper around the paper's
switch (``RecoveryModule``), which it leaves as it is.

An agent can tell that it was relocated: it stands where its last move did not take it (``StepInput.expected``).
It can then walk back to where that move should have taken it, and go on from there with its plan and memories as
they were: by its known route where there is one; where there is none (it landed in a part of the building it has
not seen), one step at a time to the candidate nearest to that node in a straight line, until its known graph holds
a route, for at most ``return_steps`` moves. Where it does not get back, the switch reads its own threshold and stop
rule from then on (``threshold``, ``stop_threshold``). numpy and the standard library only.
"""

from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from ..data.fields import check_fields, check_ranges
from .config import RecoveryConfig
from .switch import Decision, Point, RecoveryModule, StepInput, should_explore


@dataclass(frozen=True)
class RelocationConfig:
    """The defaults do nothing: a relocated agent goes on as if it had not been moved."""

    threshold: float | None = None  # c_thresh once relocated, for the rest of the episode; None: as before
    stop_threshold: float | None = None  # the switch's stop threshold once relocated; None: as before
    explores: bool = True  # once relocated, where the switch fires and does not stop: explore, or the planner acts
    return_steps: int = 0  # walk back: at most this many straight-line moves until a route is known; 0: do not
    # ... and only where every candidate's S_conf at the landing (those the switch reads) is below this: a landing
    # the planner is sure of (ahead on the path) is kept. 1.0: wherever the landing leaves a candidate below 1.
    return_threshold: float = 1.0

    def __post_init__(self):
        check_fields(self, "relocated_")
        check_ranges(self, "relocated_", at_least_0=("return_steps",),
                     fractions=("threshold", "stop_threshold", "return_threshold"))

    @property
    def acts(self) -> bool:
        """Whether a relocation changes anything (else the paper's switch runs alone)."""
        return self != RelocationConfig()

    def switch(self, config: RecoveryConfig) -> RecoveryConfig:
        """The switch once relocated: ``threshold`` as c_thresh and ``stop_threshold`` as the stop threshold, each
        where set."""
        return replace(config, confidence_threshold=config.confidence_threshold if self.threshold is None
                       else self.threshold, stop_threshold=config.stop_threshold if self.stop_threshold is None
                       else self.stop_threshold)

    # In settings files and on the command line each field is named with the prefix: ``relocated_return_steps``.
    @classmethod
    def named(cls, settings: Mapping[str, object]) -> "RelocationConfig":
        """The config from the ``relocated_*`` entries of ``settings`` (the others are left out)."""
        return cls(**{f.name: settings[SAVED + f.name] for f in fields(cls) if SAVED + f.name in settings})

    def names(self) -> dict[str, object]:
        return {SAVED + f.name: getattr(self, f.name) for f in fields(self)}


SAVED = "relocated_"
NAMES = tuple(SAVED + f.name for f in fields(RelocationConfig))


class Relocation:
    """``module`` (one episode's ``RecoveryModule``) with what it does once relocated (``config``)."""

    def __init__(self, module: RecoveryModule, config: RelocationConfig):
        self.module, self.config = module, config
        self.relocated = False  # since a step with ``StepInput.relocated``: the module reads ``config.switch``
        self.points: dict[str, Point] = {}  # every candidate's position seen so far
        self.home: str | None = None  # on the way back to it after a relocation
        self.walked_home: list[str] = []  # the nodes stood on since the relocation, on the way back

    def step(self, inp: StepInput) -> Decision:
        module = self.module
        module.observe(inp)
        if inp.candidate_points is not None and self.config.return_steps:
            self.points.update(zip(inp.candidates, map(tuple, inp.candidate_points)))
        if (inp.relocated and not self.relocated and self.home is None and self.config.return_steps
                and should_explore(module.tested(inp), self.config.return_threshold)):
            self.home, self.walked_home = inp.expected, []
        if self.home is not None:
            back = self._way_back(inp)
            if back:
                module.skip()
                return Decision(False, back, returns=True)
        if (inp.relocated and not self.relocated) or self.home is not None:  # not back: lost, and it knows
            self.relocated, self.home = True, None
            module.config = self.config.switch(module.config)
        return module.decide(inp, explore=self.config.explores or not self.relocated)

    def _way_back(self, inp: StepInput) -> list[str]:
        """The next leg home (``self.home``): its known route, the current node excluded, and then home is
        reached; else one move toward it in a straight line, while moves are left; [] where there is none."""
        self.walked_home.append(inp.node)
        try:
            route = self.module.memory.path(inp.node, self.home)[1:]
            self.home = None  # back there with the next action
            return route
        except ValueError:  # cut off from the part of the map the agent came from
            pass
        if len(self.walked_home) > self.config.return_steps or self.home not in self.points:
            return []
        step = step_toward(inp.candidates, self.points, self.points[self.home], avoid=self.walked_home)
        return [] if step is None else [step]


def step_toward(candidates: Sequence[str], points: Mapping[str, Point], target: Point,
                avoid: Collection[str] = ()) -> str | None:
    """The candidate nearest to ``target`` in a straight line (metres, 3-D: a floor away is far), among those not in
    ``avoid`` and with a known point; ties go to the earlier candidate. None where there is none."""
    best, best_distance = None, np.inf
    for c in candidates:
        if c in avoid or c not in points:
            continue
        distance = float(np.linalg.norm(np.subtract(points[c], target)))
        if distance < best_distance:
            best, best_distance = c, distance
    return best
