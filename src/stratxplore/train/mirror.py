"""The mirror augmentation (``mirror_prob``): an episode's teacher-forced rows seen reflected left to right, with
"left" and "right" swapped in its instruction (``agents.mirror`` says why that is an episode in a house that could
exist): R2R train's 61 houses seen in their mirror images too, and twice the examples of each turn (the first
decision, where the planner is weakest, is mostly a choice of direction). The sampled rollout of DUET's recipe acts
in the house as it is.
"""

import zlib
from collections.abc import Sequence

from ..data.r2r import Episode


def mirrored(episodes: Sequence[Episode], seed: int, prob: float) -> frozenset[str]:
    """The instr_ids of ``episodes`` seen reflected in the batch of ``seed``."""
    return drawn("mirror", episodes, seed, prob)


def drawn(augmentation: str, episodes: Sequence[Episode], seed: int, prob: float) -> frozenset[str]:
    """The instr_ids of ``episodes`` that ``augmentation`` changes in the batch of ``seed``: each with probability
    ``prob``, from a hash of (augmentation, seed, instr_id), so the choice depends neither on the process nor on the
    batch row, and two augmentations draw independently."""
    if prob <= 0:
        return frozenset()
    return frozenset(ep.instr_id for ep in episodes
                     if zlib.crc32(f"{augmentation}:{seed}:{ep.instr_id}".encode()) < prob * 2 ** 32)
