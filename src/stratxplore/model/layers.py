"""The cross-modal transformer layer both planners use: self-attention over the visual tokens (with an optional
additive bias per head, e.g. GASA's learned function of graph distance), cross-attention to the instruction, FFN."""

import torch
from torch import nn


class CrossModalLayer(nn.Module):
    def __init__(self, hidden: int, heads: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.self_attn = nn.MultiheadAttention(hidden, heads, dropout=dropout, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(hidden, heads, dropout=dropout, batch_first=True)
        self.ffn = nn.Sequential(nn.Linear(hidden, 4 * hidden), nn.GELU(), nn.Dropout(dropout),
                                 nn.Linear(4 * hidden, hidden))
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(3))
        self.drop = nn.Dropout(dropout)

    def forward(self, x, mask, text, text_mask, bias=None):
        """x (B, N, H), mask (B, N) True = real token, text (B, L, H), text_mask (B, L), bias (B, heads, N, N)."""
        b, n, _ = x.shape
        attn_mask = (~mask)[:, None, None, :].expand(b, self.heads, n, n)  # (B, h, N, N) True = blocked
        float_mask = torch.zeros(attn_mask.shape, dtype=x.dtype, device=x.device).masked_fill(attn_mask, float("-inf"))
        if bias is not None:
            float_mask = float_mask + bias
        h = self.self_attn(x, x, x, attn_mask=float_mask.reshape(b * self.heads, n, n), need_weights=False)[0]
        x = self.norms[0](x + self.drop(h))
        h = self.cross_attn(x, text, text, key_padding_mask=~text_mask, need_weights=False)[0]
        x = self.norms[1](x + self.drop(h))
        return self.norms[2](x + self.drop(self.ffn(x)))
