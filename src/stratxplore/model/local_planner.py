"""Local branch: a cross-modal transformer over what the agent sees where it stands.

Tokens: a stop token, one token per candidate (its direction's feature and exact angle; with ``geometry`` also its
distance, the height change to it and its number of neighbours, and the step embedding on every token), then the
context: the 36 views of the panorama (``local_branch="panorama"``, DUET's fallback), the 21 x 21 cells of the
ego-centric grid (``"bev"``: mean object embedding plus counts and navigability, with its polar position), or one
token per visible object (``"objects"``: name embedding and box area at its box's direction). C_t is the output at
the candidate tokens.
"""

from torch import nn

from .config import ModelConfig
from .layers import CrossModalLayer
from .packing import Instructions, Linear, distinct, map_distinct


class LocalPlanner(nn.Module):
    def __init__(self, config: ModelConfig):
        super().__init__()
        h = config.hidden
        self.feat = nn.Sequential(Linear(config.feature_dim, h), nn.LayerNorm(h))
        self.angle = nn.Sequential(Linear(config.angle_dim, h), nn.LayerNorm(h))
        self.kind = nn.Embedding(3, h)  # stop, candidate, context
        self.step = nn.Embedding(config.step_embeddings + 2, h) if config.geometry else None
        self.step_embeddings = config.step_embeddings
        self.layers = nn.ModuleList(CrossModalLayer(h, config.heads, config.dropout)
                                    for _ in range(config.local_layers))

    def forward(self, feats, angle, kind, mask, words: Instructions, step=None, queries=None):
        """feats (B, T, F), angle (B, T, 4 or 8) [cos h, sin h, cos e, sin e] or polar (then, with ``geometry``,
        a candidate's distance, height change, neighbours, flag), kind (B, T), mask (B, T), ``words`` the rows'
        instructions, step (B,) -> (B, T, H).
        ``queries``: the last layer updates only the stop and candidate tokens, the first Q, -> (B, Q, H) (zeros
        at the context tokens among them)."""
        feat_rows = distinct(feats.reshape(-1, feats.shape[-1]))
        angle_rows = distinct(angle.reshape(-1, angle.shape[-1]))
        x = map_distinct(self.feat, feats, feat_rows) + map_distinct(self.angle, angle, angle_rows) + self.kind(kind)
        steps = None if self.step is None else step.clamp(max=self.step_embeddings + 1)
        if steps is not None:
            x = x + self.step(steps)[:, None]
        updated = None if queries is None else mask[:, :queries] & (kind[:, :queries] < 2)  # (B, Q)
        # With one layer that updates the queries alone, the context tokens give it only their keys and values, a
        # row-wise map of their inputs: tokens alike in all of them (a view with no object, at one heading, at one
        # step: about half of a training batch's) have theirs projected once.
        alike = None
        if updated is not None and len(self.layers) == 1 and not feats.requires_grad:
            alike = (feat_rows[1] * len(angle_rows[0]) + angle_rows[1]).view(kind.shape) * 3 + kind  # (B, T)
            if steps is not None:
                alike = alike * (self.step_embeddings + 2) + steps[:, None]
        for i, layer in enumerate(self.layers):
            last = i == len(self.layers) - 1
            x = layer(x, mask, words, queries=updated if last else None, alike=alike)
        return x
