"""Settings of the recovery module: the switch and the frontier choice (``RecoveryConfig``), and how frontiers are
scored (``ScoreConfig``). The defaults are the paper's definitions; each option names a place where the authors'
released code differs (docs/recovery.md has the table), or a measured alternative."""

from dataclasses import dataclass, field
from typing import Literal

from ..data.fields import check_fields, check_ranges

SCORES = ("action", "recency", "novelty", "alignment")  # S_act, S_recency, S_novel, S_align
FRONTIER_CHOICES = ("score", "random", "nearest", "confidence", "planner", "learned")
# What frontier_choice="learned" weighs, per frontier (recovery.frontier_scorer.frontier_features).
LEARNED_FEATURES = ("S_act", "S_recency", "log S_novel", "S_align", "S normalised", "log(1 + metres)", "S_conf",
                    "log planner score")


@dataclass(frozen=True)
class ScoreConfig:
    """How each frontier is scored (S = S_act * S_recency * (S_novel + S_align), DESIGN section 6): the paper's
    definitions by default; each other option names a place where the authors' released code differs, or a score
    that discriminates better, or an ablation."""
    gamma: float = 0.1  # recency decay: S_recency = exp(gamma * (t_obs - t))
    novelty_gate: float = 2.0  # a knowledge vector enters the scene-object memory when S_novel > this
    novelty_cap: float = 10.0  # S_novel when the cosine is <= 1 / cap, or the memory is empty
    alignment_min_action: float = 0.5  # only frontiers with S_act above this are aligned (paper)

    # The released code's choices, off by default.
    novelty_measure: Literal["inverse_cosine", "l2"] = "inverse_cosine"
    alignment_gate: Literal["action", "decayed_action"] = "action"  # released: P > decayed_action_min
    decayed_action_min: float = 0.1  # P = normalised(S_act * S_recency) must exceed this (released)
    recency_in_action: bool = False  # released: S = P * (S_novel + S_align), P as above
    dtw_denominator: Literal["product", "product_plus_one", "warping_path"] = "product"  # |P||I|, released |P||I|+1

    # Frontier scores that discriminate (docs/recovery.md, "Frontier score options"); the paper's by default.
    alignment_vectors: Literal["raw", "unit"] = "raw"  # K_path as summed, or each vector scaled to unit length
    novelty_reference: Literal["memory", "current"] = "memory"  # S_novel against sum M, or the current viewpoint's K

    # Ablation: scores left out of S (S_act and S_recency become 1, S_novel and S_align 0).
    dropped: tuple[str, ...] = ()  # any of "action", "recency", "novelty", "alignment"

    def __post_init__(self):
        if isinstance(self.dropped, list):  # a JSON list becomes a tuple: the config stays hashable
            object.__setattr__(self, "dropped", tuple(self.dropped))
        check_fields(self, "scores.")
        check_ranges(self, "scores.", at_least_1=("novelty_cap",),
                     at_least_0=("gamma", "novelty_gate", "decayed_action_min"))
        unknown = set(self.dropped) - set(SCORES)
        if unknown:
            raise ValueError(f"scores.dropped: unknown scores {sorted(unknown)} (known: {', '.join(SCORES)})")

    @classmethod
    def released(cls, **overrides) -> "ScoreConfig":
        """Every difference of the released code switched on."""
        return cls(**{"novelty_measure": "l2", "alignment_gate": "decayed_action", "recency_in_action": True,
                      "dtw_denominator": "product_plus_one", **overrides})


@dataclass(frozen=True)
class RecoveryConfig:
    """The switch (when to explore) and the frontier choice (where to); ``scores`` how each frontier is scored."""
    confidence_threshold: float = 0.5  # c_thresh: explore when every candidate's S_conf is below it
    # Not the paper's: "learned" fires where a model of outcomes (``learned_switch``) predicts that exploring
    # now raises the chance of success over going on by more than ``gain_threshold``; c_thresh is then not read.
    switch: Literal["threshold", "learned"] = "threshold"
    gain_threshold: float = 0.0

    # The switch's open questions (docs/recovery.md, "The switch"): the paper's reading by default.
    switch_candidates: Literal["all", "unvisited"] = "all"  # whose S_conf the all-below test reads
    max_explorations: int | None = None  # explorations per episode; None: no cap
    cooldown: int = 0  # steps after an exploration in which the switch does not fire
    free_routes: bool = False  # a route to a frontier is not charged to the policy's move budget
    # Not the paper's: when the switch fires where the planner's stop probability is at least this, stop instead
    # of exploring (every move looking wrong can mean the agent stands at the goal); None: always explore.
    stop_threshold: float | None = None

    scores: ScoreConfig = field(default_factory=ScoreConfig)

    # Other ways to pick the target among the same frontiers (RecoveryModule also takes an oracle): best S,
    # uniform (seeded), fewest metres, the highest S_conf the planner gave the frontier when it was last a
    # candidate, the highest score a planner over the whole graph gives it now, at the step the switch fires, or
    # the best of a linear score of LEARNED_FEATURES with ``frontier_weights`` (fit by `study calibrate --switch
    # frontier_choice=learned`). Only "score" is the paper's.
    frontier_choice: Literal["score", "random", "nearest", "confidence", "planner", "learned"] = "score"
    frontier_weights: tuple[float, ...] | None = None  # one per LEARNED_FEATURES
    seed: int = 0  # of frontier_choice="random", mixed with the episode's start

    def __post_init__(self):
        if isinstance(self.frontier_weights, list):  # a JSON list becomes a tuple: the config stays hashable
            object.__setattr__(self, "frontier_weights", tuple(self.frontier_weights))
        check_fields(self)  # types, finite floats, the allowed values of every Literal
        check_ranges(self, fractions=("confidence_threshold", "stop_threshold"),
                     at_least_0=("max_explorations", "cooldown"))
        if self.frontier_weights is not None:
            object.__setattr__(self, "frontier_weights", tuple(float(w) for w in self.frontier_weights))
            if len(self.frontier_weights) != len(LEARNED_FEATURES):
                raise ValueError(f"frontier_weights: {len(self.frontier_weights)} weights, one per feature expected "
                                 f"({', '.join(LEARNED_FEATURES)})")

    @classmethod
    def released(cls, **overrides) -> "RecoveryConfig":
        """The released code's scores (``ScoreConfig.released``), the switch as given."""
        return cls(scores=ScoreConfig.released(), **overrides)
