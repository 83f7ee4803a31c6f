from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class ModelConfig:
    hidden: int = 256
    heads: int = 4
    global_layers: int = 2  # cross-modal layers over the agent's graph (GASA self-attention)
    local_layers: int = 1  # cross-modal layers over the local tokens
    dropout: float = 0.1
    feature_dim: int = 385  # per-view feature size (object embedding + coverage)
    local_branch: Literal["panorama", "bev"] = "panorama"
    bev_cells: int = 441  # 21 x 21
    max_steps: int = 20  # step embeddings
    text: Literal["minilm", "scratch"] = "minilm"  # scratch: a small random BERT (tests, ablations)
    text_dim: int = 384
    text_layers: int = 6  # used by "scratch" only; MiniLM has 6
    freeze_text: bool = True  # frozen MiniLM: its outputs are cached per instruction (several times faster)
    vocab_size: int = 30522
    mrc_classes: int = 0  # object vocabulary size for masked region classification (0: no MRC head)
    og_dim: int = 0  # object embedding size for REVERIE object grounding (0: no OG head)
