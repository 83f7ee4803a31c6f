import random
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

from ..env.batch import Observation


@dataclass(frozen=True)
class RandomWalkConfig:
    steps: int = 5  # moves before stopping (R2R references have 4 to 6 edges)
    seed: int = 0


class RandomWalkAgent:
    """Moves to a uniformly random neighbour ``steps`` times, avoiding the node it just left when it can.

    Each episode has its own generator seeded by ``(seed, instr_id)``, so results do not depend on batching.
    """

    name = "random"

    def __init__(self, config: RandomWalkConfig = RandomWalkConfig()):
        self.config = config
        self._rngs: dict[str, random.Random] = {}
        self._previous: dict[str, str | None] = {}

    def reset(self, observations: Sequence[Observation]) -> None:
        self._rngs = {o.instr_id: random.Random(zlib.crc32(f"{self.config.seed}:{o.instr_id}".encode()))
                      for o in observations}
        self._previous = {o.instr_id: None for o in observations}

    def act(self, observations: Sequence[Observation]) -> list[str | None]:
        actions = []
        for o in observations:
            if o.done or o.step >= self.config.steps or not o.candidates:
                actions.append(None)
                continue
            options = [c.viewpoint_id for c in o.candidates if c.viewpoint_id != self._previous[o.instr_id]]
            choice = self._rngs[o.instr_id].choice(options or [c.viewpoint_id for c in o.candidates])
            self._previous[o.instr_id] = o.viewpoint
            actions.append(choice)
        return actions
