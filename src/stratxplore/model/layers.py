"""The cross-modal transformer layer both planners use: self-attention over the visual tokens (with an optional
additive bias per head, e.g. GASA's learned function of graph distance), cross-attention to the instruction, FFN.

Dropout is on the three residual branches only: drawing masks is slow on a CPU, and those on the attention
probabilities and inside the FFN (the widest tensor) are the largest, for regularisation the residual dropout
already gives.

Several rows may share one instruction (the steps of a teacher-forced rollout in one batch): ``text`` holds each
distinct instruction once and ``text_index`` (B,) says which one a row reads, so its keys and values are projected
once per instruction, not once per row.
"""

import torch
import torch.nn.functional as F
from torch import nn


class CrossModalLayer(nn.Module):
    def __init__(self, hidden: int, heads: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.self_attn = nn.MultiheadAttention(hidden, heads, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(hidden, heads, batch_first=True)
        # Index 2 held the FFN's inner dropout: kept as an identity so saved weights keep their names.
        self.ffn = nn.Sequential(nn.Linear(hidden, 4 * hidden), nn.GELU(), nn.Identity(), nn.Linear(4 * hidden, hidden))
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(3))
        self.drop = nn.Dropout(dropout)

    def forward(self, x, mask, text, text_mask, bias=None, text_index=None):
        """x (B, N, H), mask (B, N) True = real token, text (U, L, H), text_mask (U, L), bias (B, heads, N, N),
        text_index (B,) into the U instructions (None: U = B, row i reads instruction i)."""
        b, n, _ = x.shape
        attn_mask = (~mask)[:, None, None, :].expand(b, self.heads, n, n)  # (B, h, N, N) True = blocked
        float_mask = torch.zeros(attn_mask.shape, dtype=x.dtype, device=x.device).masked_fill(attn_mask, float("-inf"))
        if bias is not None:
            float_mask = float_mask + bias
        h = self.self_attn(x, x, x, attn_mask=float_mask.reshape(b * self.heads, n, n), need_weights=False)[0]
        x = self.norms[0](x + self.drop(h))
        x = self.norms[1](x + self.drop(self.attend_text(x, text, text_mask, text_index)))
        return self.norms[2](x + self.drop(self.ffn(x)))

    def attend_text(self, x, text, text_mask, text_index=None):
        """``cross_attn`` (nn.MultiheadAttention's weights and arithmetic) with keys and values projected per
        instruction. x (B, N, H), text (U, L, H) -> (B, N, H)."""
        attn, (b, n, hidden) = self.cross_attn, x.shape
        w, bias = attn.in_proj_weight, attn.in_proj_bias
        q = F.linear(x, w[:hidden], bias[:hidden])  # (B, N, H)
        kv = F.linear(text, w[hidden:], bias[hidden:])  # (U, L, 2H)
        if text_index is not None:  # rows pick their instruction by a one-hot product: exact, and its backward
            # sums in a fixed order (an index's backward accumulates in parallel, in any order)
            pick = F.one_hot(text_index, len(text)).to(kv.dtype)  # (B, U)
            kv, text_mask = (pick @ kv.flatten(1)).view(b, *kv.shape[1:]), text_mask[text_index]  # (B, L, 2H)
        k, v = kv.chunk(2, -1)

        def split(t):  # (B, T, H) -> (B, heads, T, H / heads)
            return t.reshape(b, -1, self.heads, hidden // self.heads).transpose(1, 2)

        out = F.scaled_dot_product_attention(split(q), split(k), split(v), attn_mask=text_mask[:, None, None, :])
        return attn.out_proj(out.transpose(1, 2).reshape(b, n, hidden))
