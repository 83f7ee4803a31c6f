"""The selection split: a fixed set of R2R train's houses held out of every training set (DESIGN section 9).

val_seen's houses are in train, so an option chosen there is rewarded for memorising houses; val_unseen is the
reported split. ``heldout`` is the third kind: houses no training set contains (R2R train, R4R train, REVERIE train,
pre-training), so choosing on it is choosing on new houses. Every option, threshold and epoch is chosen there.

56 of train's 61 houses are also val_seen's, so no tenth of train lies outside it; the draw takes the houses with
the fewest val_seen instructions per train instruction first (the seed orders the ties), until they hold a tenth of
train's instructions. 33 of val_seen's 1,021 episodes are then in held-out houses. The houses are listed here so
that the split never moves; a test draws them again and checks the list.
"""

import random
from collections.abc import Sequence
from typing import Protocol

HELDOUT_SEED = 0
HELDOUT_FRACTION = 0.1
# 9 of train's 61 houses: 470 paths, 1,416 of its 14,039 instructions (10.1%).
HELDOUT_SCANS = frozenset({
    "D7G3Y4RVNrH", "EDJbREhghzL", "GdvgFV5R1Z5", "HxpKQynjfin", "JmbYfDe2QKZ",
    "SN83YJsR3w2", "VVfe2KiqLaN", "YmJkqBEsHnH", "gTV8FGcVJC9",
})


class _Path(Protocol):
    scan: str
    instructions: Sequence[str]


def draw_heldout_scans(train: Sequence[_Path], val_seen: Sequence[_Path], fraction: float = HELDOUT_FRACTION,
                       seed: int = HELDOUT_SEED) -> frozenset[str]:
    """Train's houses, fewest val_seen instructions per train instruction first (ties in a seeded random order),
    taken until they hold ``fraction`` of train's instructions."""
    count, seen = _instructions(train), _instructions(val_seen)
    order = sorted(count)
    random.Random(seed).shuffle(order)
    order.sort(key=lambda scan: seen.get(scan, 0) / count[scan])  # stable: the seed's order among ties
    chosen, held = [], 0
    for scan in order:
        if held >= fraction * sum(count.values()):
            break
        chosen.append(scan)
        held += count[scan]
    return frozenset(chosen)


def _instructions(paths: Sequence[_Path]) -> dict[str, int]:
    count: dict[str, int] = {}
    for p in paths:
        count[p.scan] = count.get(p.scan, 0) + len(p.instructions)
    return count
