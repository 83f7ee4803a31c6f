"""The move an instruction's opening words name ("turn left ...", "turn around ...", "walk straight ..."), the
compass (the candidate nearest that move; a reference in ``study planner``), and the planner's first-step prior
toward it (``NeuralPolicy(opening_prior=beta)``; not the paper's).

At the first decision the agent stands where the instruction starts, so an opening that names a turn names the
heading of the first move relative to the agent. In houses it has not seen the planner takes that turn less often
than a compass that reads nothing else (results/planner_val_unseen/README.md); the prior multiplies the
planner's probability of each first-step candidate by ``exp(beta * cos(h - h_named))``, a product of the two.
"""

import math
import re

import torch

# How an instruction opens, for the first decision: it names the first turn, or leaves it to the scene.
OPENINGS = (("turn around", re.compile(r"^\W*(turn|spin|head)\s+(around|back)\b", re.IGNORECASE)),
            ("turn left", re.compile(r"^\W*(turn|go|head|veer|bear)\s+(to\s+(your|the)\s+)?left\b", re.IGNORECASE)),
            ("turn right", re.compile(r"^\W*(turn|go|head|veer|bear)\s+(to\s+(your|the)\s+)?right\b",
                                      re.IGNORECASE)),
            ("straight", re.compile(r"^\W*(walk|go|head|move|continue)\s+(straight|forward)\b", re.IGNORECASE)))

# The direction each opening names, relative to the agent's heading (clockwise positive: right is +90 degrees).
COMPASS = {"turn around": math.pi, "turn left": -math.pi / 2, "turn right": math.pi / 2, "straight": 0.0}


def opening(text: str) -> str:
    """The first move an instruction names in its opening words (``OPENINGS``), or "other"."""
    return next((name for name, pattern in OPENINGS if pattern.search(text)), "other")


def compass_choice(candidate_angles: torch.Tensor, heading: float) -> int:
    """The slot (1-based) of the candidate whose relative heading (``candidate_angles`` (C, >=2): cos h, sin h)
    lies nearest ``heading``."""
    gap = torch.cos(torch.atan2(candidate_angles[:, 1], candidate_angles[:, 0]) - heading)  # 1 = on the heading
    return int(gap.argmax()) + 1


def opening_bias(candidate_angles: torch.Tensor, cand_mask: torch.Tensor, steps: torch.Tensor,
                 instructions, weight: float) -> torch.Tensor:
    """(B, C) the log-prior ``weight * cos(h - h_named)`` of each candidate (``candidate_angles`` (B, C, >=2):
    cos h, sin h of its heading relative to the agent), at the rows of the first step (``steps`` (B,) == 0) whose
    instruction's opening names a move; zero elsewhere and at the padding (``cand_mask`` False)."""
    named = [COMPASS.get(opening(text)) for text in instructions]
    device = candidate_angles.device
    heading = torch.tensor([0.0 if h is None else h for h in named], dtype=candidate_angles.dtype, device=device)
    applies = torch.tensor([h is not None for h in named], device=device) & (steps == 0)  # (B,)
    # cos(h - H) = cos h cos H + sin h sin H
    gap = candidate_angles[..., 0] * heading.cos()[:, None] + candidate_angles[..., 1] * heading.sin()[:, None]
    return weight * gap * (cand_mask & applies[:, None])
