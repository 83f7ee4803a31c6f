"""The cross-modal transformer layer both planners use: self-attention over the visual tokens (with an optional
additive bias per head, e.g. GASA's learned function of graph distance), cross-attention to the instruction, FFN;
and the optional trainable layer over the instruction's tokens (``TextLayer``). Post-norm, as DUET's.

Dropout is on the three residual branches only: drawing masks is slow on a CPU, and those on the attention
probabilities and inside the FFN (the widest tensor) are the largest, for regularisation the residual dropout
already gives.

How they are made fast on a CPU (the real tokens packed, projections shared, row counts on a grid) is in
``packing``; what they compute is here.
"""

import torch
from torch import nn

from .packing import FastDropout, Instructions, Linear, Tokens, attend, attention, on_grid_rows, padded_linear


class CrossModalLayer(nn.Module):
    def __init__(self, hidden: int, heads: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.self_attn = nn.MultiheadAttention(hidden, heads, batch_first=True)
        self.cross_attn = nn.MultiheadAttention(hidden, heads, batch_first=True)
        # Index 2 held the FFN's inner dropout: kept as an identity so saved weights keep their names.
        self.ffn = nn.Sequential(Linear(hidden, 4 * hidden), nn.GELU(), nn.Identity(), Linear(4 * hidden, hidden))
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(3))
        self.drop = FastDropout(dropout)

    def forward(self, x, mask, words: Instructions, bias=None, queries=None, alike=None):
        """x (B, N, H), mask (B, N) True = real token, ``words`` the instructions of the B rows, bias (B, heads,
        N, N). ``queries`` (B, Q) True = a real token to update among the first Q (keys and values still from all
        N), -> (B, Q, H): the same outputs there as without, and zeros at the other tokens, as at the padding.
        ``alike`` (B, N), with ``queries``: ids of the tokens whose x is the same (``Tokens``), whose keys and
        values are then projected once."""
        if alike is not None and queries is None:
            raise ValueError("alike tokens share keys and values only where the layer updates queries alone")
        q = x.shape[1] if queries is None else queries.shape[1]
        keys = Tokens(mask, alike)
        rows = keys if queries is None else Tokens(queries)
        blocked = (~mask)[:, None, None, :]  # (B, 1, 1, N)
        if bias is None:  # one row of the mask per batch row, broadcast over heads and queries by the kernel
            float_mask = torch.zeros(blocked.shape, device=x.device).masked_fill(blocked, float("-inf"))
        else:  # (B, h, Q, N); filling the bias gives the bits of (0 or -inf) + bias without a tensor of zeros
            float_mask = bias[:, :, :q].float().masked_fill(blocked, float("-inf"))
        x_keys = keys.pack(x)  # (T, H)
        x = x_keys if queries is None else rows.pack(x[:, :q])  # (T_Q, H)
        x = self.norms[0](x + self.drop(attend(self.self_attn, self.heads, x, x_keys, float_mask, rows=rows,
                                               source_rows=keys)))
        x = self.norms[1](x + self.drop(self.attend_text(x, words, rows)))
        return rows.unpack(self.norms[2](x + self.drop(on_grid_rows(self.ffn, x))))

    def start_near_identity(self) -> None:
        """Zero the output maps of the three residual branches, so that the layer passes its input through its
        LayerNorms only: a layer stacked on trained ones starts close to what they computed (a post-norm layer can
        be no closer), and learns its branches from there (their output maps get gradients at once)."""
        with torch.no_grad():
            for out in (self.self_attn.out_proj, self.cross_attn.out_proj, self.ffn[3]):
                out.weight.zero_()
                out.bias.zero_()

    def attend_text(self, x, words: Instructions, rows=None):
        """``cross_attn`` to each row's instruction, its keys and values projected once per instruction
        (``Instructions.projected``). x (B, N, H), or with ``rows`` (a ``Tokens``) its real tokens packed (T, H)."""
        hidden, w, bias = self.cross_attn.embed_dim, self.cross_attn.in_proj_weight, self.cross_attn.in_proj_bias
        return attention(self.cross_attn, self.heads, padded_linear(x, w[:hidden], bias[:hidden]),
                         words.projected(self.cross_attn), words.mask[words.index][:, None, None, :], rows,
                         words.index)


class TextLayer(nn.Module):
    """A trainable layer over the instruction's tokens (self-attention, FFN) on top of a frozen encoder: pre-norm,
    with the output maps of both residual branches starting at zero, so that it starts as the exact identity and a
    planner trained without it loads unchanged (``model.text_adapter_layers``)."""

    def __init__(self, hidden: int, heads: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.self_attn = nn.MultiheadAttention(hidden, heads, batch_first=True)
        self.ffn = nn.Sequential(Linear(hidden, 4 * hidden), nn.GELU(), Linear(4 * hidden, hidden))
        self.norms = nn.ModuleList(nn.LayerNorm(hidden) for _ in range(2))
        self.drop = FastDropout(dropout)
        with torch.no_grad():
            for out in (self.self_attn.out_proj, self.ffn[2]):
                out.weight.zero_()
                out.bias.zero_()

    def forward(self, x, mask):
        """x (U, L, H), mask (U, L) True = real token -> (U, L, H), zeros at the padding."""
        words = Tokens(mask)
        x = words.pack(x)  # (T, H)
        y = self.norms[0](x)
        x = x + self.drop(attend(self.self_attn, self.heads, y, y, mask[:, None, None, :], rows=words,
                                 source_rows=words))
        return words.unpack(x + self.drop(on_grid_rows(self.ffn, self.norms[1](x))))
