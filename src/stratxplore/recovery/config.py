"""Settings of the recovery module. The defaults are the paper's definitions; each option names a place where the
authors' released code differs (docs/recovery.md has the table)."""

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class RecoveryConfig:
    confidence_threshold: float = 0.5  # c_thresh: explore when every candidate's S_conf is below it
    gamma: float = 0.1  # recency decay: S_recency = exp(gamma * (t_obs - t))
    novelty_gate: float = 2.0  # a knowledge vector enters the scene-object memory when S_novel > this
    novelty_cap: float = 10.0  # S_novel when the cosine is <= 1 / cap, or the memory is empty
    alignment_min_action: float = 0.5  # only frontiers with S_act above this are aligned (paper)

    # The released code's choices, off by default.
    novelty_measure: Literal["inverse_cosine", "l2"] = "inverse_cosine"
    alignment_gate: Literal["action", "decayed_action"] = "action"  # released: P > decayed_action_min
    decayed_action_min: float = 0.1  # P = normalised(S_act * S_recency) must exceed this (released)
    recency_in_action: bool = False  # released: S = P * (S_novel + S_align), P as above
    dtw_denominator: Literal["product", "product_plus_one"] = "product"  # |P||I| or |P||I| + 1

    def __post_init__(self):
        if not 0 <= self.confidence_threshold <= 1:
            raise ValueError(f"confidence_threshold must be in [0, 1], got {self.confidence_threshold}")
        if self.gamma < 0 or self.novelty_cap < 1 or self.novelty_gate < 0:
            raise ValueError("gamma and novelty_gate must be >= 0 and novelty_cap >= 1")

    @classmethod
    def released(cls, **overrides) -> "RecoveryConfig":
        """Every difference of the released code switched on."""
        return cls(**{"novelty_measure": "l2", "alignment_gate": "decayed_action", "recency_in_action": True,
                      "dtw_denominator": "product_plus_one", **overrides})
