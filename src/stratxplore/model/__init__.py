"""PyTorch modules of the neural planner: text encoder, global and local cross-modal transformers, fusion, heads."""

from .config import ModelConfig
from .planner import StratXplorePlanner

__all__ = ["ModelConfig", "StratXplorePlanner"]
