"""Training targets the recovery module defines (used by the training code; numpy only)."""

from typing import Literal

import numpy as np

ON_TRACK, DEVIATED, RECOVERING = 0, 1, 2


def confidence_targets(distance_to_path: np.ndarray, d_max: float = 3.0,
                       variant: Literal["one_minus_distance", "softmax"] = "one_minus_distance") -> np.ndarray:
    """Target of S_conf per candidate from d_c, its distance to the nearest ground-truth node.

    Paper: y = 1 - d_c / d_max, clipped to [0, 1] (d_max = 3 m, the success radius, by default).
    Released code: a softmax over the candidates of -d_c.
    """
    d = np.asarray(distance_to_path, dtype=float)
    if variant == "softmax":
        z = np.exp(-(d - d.min()))
        return z / z.sum()
    return np.clip(1.0 - d / d_max, 0.0, 1.0)


def deviation_label_codes(swapped: bool = False) -> dict[str, int]:
    """Class ids of the deviation head: on track 0, deviated 1, recovering 2 (the released code swaps 1 and 2)."""
    return {"on_track": ON_TRACK, "deviated": RECOVERING if swapped else DEVIATED,
            "recovering": DEVIATED if swapped else RECOVERING}
