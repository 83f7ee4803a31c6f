"""An episode seen reflected left to right, for the planner.

The planner reads every direction as the cosine and sine of a heading relative to the agent. Reflecting the house
about the agent's heading axis negates each sine and changes nothing else it reads: distances, height changes,
neighbour counts, graph distances, the objects' embeddings. With "left" and "right" swapped in the instruction, the
reflection is an episode in a house that could exist, whose reference path is still the shortest one. Training uses
it to see each turn twice (``train.mirror``); at inference a planner may average its step over both
(``NeuralPolicy(mirror_ensemble=True)``). Only the panorama's tokens are known to reflect this way.
"""

import re

import torch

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


def padded_text(ids: list[list[int]]) -> tuple[torch.Tensor, torch.Tensor]:
    """(B, L) token ids and their mask, right-padded to the longest."""
    width = max(map(len, ids))
    text = torch.zeros(len(ids), width, dtype=torch.long)
    mask = torch.zeros(len(ids), width, dtype=torch.bool)
    for j, row in enumerate(ids):
        text[j, :len(row)] = torch.tensor(row, dtype=torch.long)
        mask[j, :len(row)] = True
    return text, mask
