"""Local branch: a cross-modal transformer over what the agent sees where it stands.

Tokens: a stop token, one token per candidate (its direction's feature and exact angle), then the context: the 36
views of the panorama (``local_branch="panorama"``, DUET's fallback) or the 21 x 21 cells of the ego-centric grid
(``"bev"``: mean object embedding plus counts and navigability, with its polar position). C_t is the output at the
candidate tokens.
"""

from torch import nn

from .config import ModelConfig
from .layers import CrossModalLayer


class LocalPlanner(nn.Module):
    def __init__(self, config: ModelConfig):
        super().__init__()
        h = config.hidden
        self.feat = nn.Sequential(nn.Linear(config.feature_dim, h), nn.LayerNorm(h))
        self.angle = nn.Sequential(nn.Linear(4, h), nn.LayerNorm(h))
        self.kind = nn.Embedding(3, h)  # stop, candidate, context
        self.layers = nn.ModuleList(CrossModalLayer(h, config.heads, config.dropout)
                                    for _ in range(config.local_layers))

    def forward(self, feats, angle, kind, mask, text, text_mask):
        """feats (B, T, F), angle (B, T, 4) [cos h, sin h, cos e, sin e] or polar, kind (B, T), mask (B, T)
        -> (B, T, H)."""
        x = self.feat(feats) + self.angle(angle) + self.kind(kind)
        for layer in self.layers:
            x = layer(x, mask, text, text_mask)
        return x
