"""First-view dropout (``first_view_dropout``): an episode's first decision seen without its views.

The first decision is where the planner is weakest in new houses (study planner: 0.58 on val_unseen, 0.67 on
val_seen), and there a compass that reads only the instruction's opening turn ("turn left", "turn around") and the
candidates' headings is right more often than the planner wherever the opening names a turn. The views of a house
it has seen tell the planner where its training paths went; in a new house they mislead it. With the views hidden
(every view and node feature zeroed) the first decision can be learned only from the words, the candidates'
headings and the graph's geometry, so training with some first decisions blind makes that path strong enough to
count when the views are there. Measured (results/first_view_dropout/table.md), at p = 0.5 it does so only a little: the
hidden pass gains 0.012 on val_unseen and the first step with the views 0.006, within a rerun's spread; off by
default.
"""

from collections.abc import Sequence

from ..data.r2r import Episode
from .mirror import drawn

VIEW_INPUTS = ("node_feats", "local_feats")  # all the planner reads of what the views hold


def blind_starts(episodes: Sequence[Episode], seed: int, prob: float) -> frozenset[str]:
    """The instr_ids of ``episodes`` whose first decision is seen without views in the batch of ``seed``."""
    return drawn("first_view_dropout", episodes, seed, prob)


def hide_first_views(rows: dict) -> dict:
    """An episode's planner inputs (R, ...) with every view and node feature zeroed in its first decision's row
    (``local_step`` 0); the other rows, and every angle, distance and mask, as they were."""
    first = rows["local_step"] == 0  # (R,)
    return {**rows, **{key: rows[key] * ~first.view(-1, *[1] * (rows[key].dim() - 1)) for key in VIEW_INPUTS}}
