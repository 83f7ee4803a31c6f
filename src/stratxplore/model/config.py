from dataclasses import dataclass
from typing import Literal

from ..data.fields import check_fields, check_ranges

# Fields added after the first released checkpoints, with the values that reproduce them: a saved configuration
# without one of these fields was trained without it.
LEGACY = {"geometry": False, "confidence_input": "local", "revisit": False}
# Fields renamed since, by their old names: a saved configuration or a YAML file with the old name still reads.
RENAMED = {"max_steps": "step_embeddings"}


@dataclass(frozen=True)
class ModelConfig:
    hidden: int = 256
    heads: int = 4
    global_layers: int = 2  # cross-modal layers over the agent's graph (GASA self-attention)
    local_layers: int = 1  # cross-modal layers over the local tokens
    dropout: float = 0.1
    # Environmental dropout (EnvDrop, Tan et al. 2019) in training: one mask over the feature channels per decision,
    # shared by every view and node of it, so that objects read as they might in an unseen house; 0 = off.
    feature_dropout: float = 0.0
    feature_dim: int = 385  # per-view feature size (object embedding + coverage)
    local_branch: Literal["panorama", "bev", "objects"] = "panorama"  # the local branch's context tokens
    bev_cells: int = 441  # 21 x 21
    step_embeddings: int = 20  # steps told apart by the step embeddings (later ones share the last)
    text: Literal["minilm", "scratch"] = "minilm"  # scratch: a small random BERT (tests, ablations)
    text_dim: int = 384
    text_layers: int = 6  # used by "scratch" only; MiniLM has 6
    freeze_text: bool = True  # frozen MiniLM: its outputs are cached per instruction (several times faster)
    # Trainable layers over the instruction's projected tokens (self-attention and FFN, hidden size), after the
    # encoder and its cache: DUET fine-tunes its language encoder, which a frozen MiniLM cannot do; 0 = none.
    text_adapter_layers: int = 0
    vocab_size: int = 30522
    mrc_classes: int = 0  # object vocabulary size for masked region classification (0: no MRC head)
    og_dim: int = 0  # object embedding size for REVERIE object grounding (0: no OG head)
    # What the planner sees beyond the views: in the local branch the step and, per candidate, its distance, the
    # height change to it (stairs) and its number of neighbours (junctions); in the global branch DUET's pose terms
    # (known-route distance and hops from the agent, a current-node flag).
    geometry: bool = True
    # S_conf = sigmoid(FFN_c(...)) reads the candidate's local state ("local", the paper's C_t), or that together
    # with the global state of the candidate's node and of the stop token ("local+global").
    confidence_input: Literal["local", "local+global"] = "local+global"
    # Visited nodes (not the current one) are actions too, so a passed goal can be walked back to.
    revisit: bool = True

    def __post_init__(self):
        check_fields(self, "model.")
        check_ranges(self, "model.", at_least_1=("hidden", "heads", "feature_dim", "bev_cells", "step_embeddings",
                                                 "text_dim", "text_layers", "vocab_size"),
                     at_least_0=("global_layers", "local_layers", "text_adapter_layers", "mrc_classes", "og_dim"),
                     fractions=("dropout", "feature_dropout"))
        if self.hidden % self.heads:
            raise ValueError(f"model.hidden ({self.hidden}) must be a multiple of model.heads ({self.heads})")

    @classmethod
    def read(cls, fields: dict) -> "ModelConfig":
        """A configuration from a file: fields by their current names or their ``RENAMED`` old ones."""
        return cls(**renamed(fields))

    @classmethod
    def saved(cls, fields: dict) -> "ModelConfig":
        """The configuration a checkpoint was saved with (absent fields take their ``LEGACY`` values)."""
        return cls(**{**LEGACY, **renamed(fields)})

    @property
    def pose_dim(self) -> int:
        return 8 if self.geometry else 5

    @property
    def angle_dim(self) -> int:
        return 8 if self.geometry else 4


def renamed(fields: dict) -> dict:
    """``fields`` with every old name of ``RENAMED`` given its new one (both at once is an error)."""
    both = [old for old, new in RENAMED.items() if old in fields and new in fields]
    if both:
        raise ValueError(f"model.{both[0]} is the old name of model.{RENAMED[both[0]]}: give one of them")
    return {RENAMED.get(k, k): v for k, v in fields.items()}
