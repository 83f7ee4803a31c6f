"""The mirror augmentation: an episode seen reflected left to right (``mirror_prob``).

The planner reads every direction as the cosine and sine of a heading relative to the agent. Reflecting the house
about the agent's heading axis negates each sine and changes nothing else it reads: distances, height changes,
neighbour counts, graph distances, the objects' embeddings. With "left" and "right" swapped in the instruction, the
reflection is an episode in a house that could exist, whose reference path is still the shortest one: R2R train's
61 houses seen in their mirror images too, and twice the examples of each turn (the first decision, where the
planner is weakest, is mostly a choice of direction). The teacher-forced rows are reflected (the sampled rollout of
DUET's recipe acts in the house as it is); only the panorama's tokens are known to reflect this way.
"""

import re
import zlib
from collections.abc import Sequence

from ..data.r2r import Episode

SIDES = re.compile(r"\b(left|right)\b", re.IGNORECASE)
# The channel of each planner input that holds sin(heading relative to the agent): [cos h, sin h, cos e, sin e, ...].
SINE_CHANNEL = {"local_angle": 1, "node_pose": 1}


def swap_left_right(text: str) -> str:
    """``text`` with the words "left" and "right" exchanged (capitalisation kept)."""
    def swap(m):
        word = "right" if m.group(0).lower() == "left" else "left"
        return word.capitalize() if m.group(0)[0].isupper() else word

    return SIDES.sub(swap, text)


def mirror_rows(rows: dict) -> dict:
    """Planner inputs (any leading dims) reflected left to right: the sine of every relative heading negated."""
    out = dict(rows)
    for key, channel in SINE_CHANNEL.items():
        reflected = rows[key].clone()
        reflected[..., channel] = -reflected[..., channel]
        out[key] = reflected
    return out


def mirrored(episodes: Sequence[Episode], seed: int, prob: float) -> frozenset[str]:
    """The instr_ids of ``episodes`` seen reflected in the batch of ``seed``: each with probability ``prob``, from a
    hash of (seed, instr_id), so the choice does not depend on the process or the batch row."""
    if prob <= 0:
        return frozenset()
    return frozenset(ep.instr_id for ep in episodes
                     if zlib.crc32(f"mirror:{seed}:{ep.instr_id}".encode()) < prob * 2 ** 32)
