"""How the layers are made fast on a CPU, apart from what they compute (``layers``): the same values and
gradients as the plain computation, in less work.

Under bfloat16 autocast every linear map pads its rows to a coarse grid of sizes (``Linear``, ``padded_linear``):
oneDNN compiles a kernel for each matrix shape it meets (about 5 ms each, ten times the product itself), and the
row count of a batch of rollouts changes every batch. ``FastDropout`` draws the masks it keeps four times faster
than ``nn.Dropout`` on a CPU.

Several rows may share one instruction (the steps of a teacher-forced rollout in one batch): ``Instructions`` holds
each distinct instruction once and the one each row reads, and keeps each cross-attention's keys and values of them,
so that they are projected once per instruction, not once per row, nor once per forward when a batch's rows go
through the planner in several groups.

The row-wise work (projections, FFN, LayerNorm, dropout) runs on the real tokens alone, packed (``Tokens``); only
the attention sees the padding, through its mask. A batch of rollouts pads every graph to its largest and every
instruction to its longest: with the local branch's views among its first tokens, that was almost a third of a
training batch's products (``benchmarks/bench_packing.py``). A layer's output is zero at the padding.

The features the planner reads are data, and a batch of rollouts repeats them: the maps of a view's or a node's
feature run once per distinct row (``map_distinct``, ``distinct``), and so do the keys and values of local tokens
alike in all their inputs (``Tokens`` with ``alike``).
"""

import functools
from dataclasses import dataclass, field, replace

import torch
import torch.nn.functional as F
from torch import nn


@dataclass
class Instructions:
    """The instructions a batch of rows reads: ``text`` (U, L, H) each distinct one once, ``mask`` (U, L) True = a
    real token, ``index`` (B,) the one row i reads. ``keys_values`` keeps, per cross-attention module, its keys and
    values of the U instructions, computed at the first forward that asks: the groups of rows of one batch
    (``rows``) share them, and their gradients meet there."""

    text: torch.Tensor
    mask: torch.Tensor
    index: torch.Tensor
    keys_values: dict = field(default_factory=dict)

    def rows(self, rows: torch.Tensor) -> "Instructions":
        """The instructions of the rows ``rows`` (B',) of the batch, sharing the projections made so far."""
        return replace(self, index=self.index[rows])

    def projected(self, attn: nn.MultiheadAttention) -> tuple[torch.Tensor, torch.Tensor]:
        """``attn``'s keys and values of the instructions, each (U, L, H) float32, zeros at the padding."""
        if attn not in self.keys_values:
            words = Tokens(self.mask)
            self.keys_values[attn] = keys_values(attn, words.pack(self.text), words)
        return self.keys_values[attn]


def attend(attn: nn.MultiheadAttention, heads: int, x, source, mask, rows=None, source_rows=None):
    """``attn``'s weights and arithmetic (nn.MultiheadAttention's): queries from x (B, Q, H), keys and values
    from ``source`` (B, S, H), ``mask`` (B, heads or 1, Q, S) additive or boolean (True = attend). -> (B, Q, H).
    With ``rows`` (``source_rows``), a ``Tokens``, x (source) holds only its real tokens, packed, and so does the
    output: the projections run on those alone, and only the attention itself sees the padding.

    The projections may run in bfloat16 (autocast); the attention itself always runs in float32, where a
    CPU's fused kernel is several times faster in its backward than in bfloat16."""
    hidden, w, bias = attn.embed_dim, attn.in_proj_weight, attn.in_proj_bias
    if x is source:  # one product for all three (autocast casts the whole weight once per forward)
        q, k, v = padded_linear(x, w, bias).chunk(3, -1)  # (B, N, H) each
        kv = padded_float(k, source_rows), padded_float(v, source_rows)
    else:
        q = padded_linear(x, w[:hidden], bias[:hidden])  # (B, Q, H)
        kv = keys_values(attn, source, source_rows)
    return attention(attn, heads, q, kv, mask, rows)


def keys_values(attn: nn.MultiheadAttention, source, source_rows=None) -> tuple[torch.Tensor, torch.Tensor]:
    """``attn``'s keys and values of ``source`` (U, S, H), or with ``source_rows`` its real tokens packed (T, H):
    -> (U, S, H) each, float32, zeros at the padding. Kept apart from here on: the attention reads them apart, and
    a (U, S, 2H) tensor of both would be cut in two at every use, and its gradient put back together."""
    hidden = attn.embed_dim
    k, v = padded_linear(source, attn.in_proj_weight[hidden:], attn.in_proj_bias[hidden:]).chunk(2, -1)
    return padded_float(k, source_rows), padded_float(v, source_rows)


def padded_float(x: torch.Tensor, rows=None) -> torch.Tensor:
    """``x`` in float32 (the attention's type), unpacked by ``rows`` (a ``Tokens``) when it holds packed tokens."""
    with torch.autocast(x.device.type, enabled=False):
        return x.float() if rows is None else rows.unpack(x.float())


def attention(attn: nn.MultiheadAttention, heads: int, q, kv, mask, rows=None, index=None):
    """The attention and ``attn``'s output map: queries q (B, Q, H), or with ``rows`` the real tokens packed
    (T, H); keys and values kv, (U, S, H) each, float32, row i reading ``kv[index[i]]`` (None: U = B, row i its
    own); ``mask`` as in ``attend``. -> (B, Q, H), or (T, H) with ``rows``. Always in float32 (see ``attend``)."""
    hidden = attn.embed_dim
    q = padded_float(q, rows)
    k, v = kv
    with torch.autocast(q.device.type, enabled=False):
        if index is not None:  # index_select, not k[index]: its backward (index_add) sums on a CPU in a
            # fixed order, where advanced indexing's (index_put) accumulates in parallel, in any order
            k, v = k.index_select(0, index), v.index_select(0, index)  # (B, S, H)
        b, nq = q.shape[:2]

        def split(t):  # (B, T, H) -> (B, heads, T, H / heads)
            return t.reshape(b, -1, heads, hidden // heads).transpose(1, 2)

        out = F.scaled_dot_product_attention(split(q), split(k), split(v), attn_mask=mask)
        out = out.transpose(1, 2).reshape(b, nq, hidden)
        if rows is not None:
            out = rows.pack(out)
    return padded_linear(out, attn.out_proj.weight, attn.out_proj.bias)


class Tokens:
    """The real tokens of a padded batch, from its (B, N) mask: ``pack`` keeps them, (B, N, D) -> (T, D), and
    ``unpack`` puts T rows back, with zeros at the padding. With ``alike`` (B, N) ids, tokens of equal id count
    once: ``pack`` keeps the first of each, and ``unpack`` puts its row back at every token of its id (so that a
    row-wise map of tokens alike in all their inputs runs once for them)."""

    def __init__(self, mask: torch.Tensor, alike: torch.Tensor | None = None):
        self.shape = mask.shape
        self.index = mask.reshape(-1).nonzero().squeeze(1)  # (T,) into the B * N flattened tokens
        self.inverse = None
        if alike is not None:
            ids, inverse = torch.unique(alike.reshape(-1)[self.index], return_inverse=True)
            first = _first_of(inverse, len(ids))
            # (B * N,) the packed row of each token; the padding reads a row of zeros after the last
            self.inverse = torch.full((mask.numel(),), len(first), dtype=torch.long, device=mask.device)
            self.inverse.index_copy_(0, self.index, inverse)
            self.index = self.index[first]

    def pack(self, x: torch.Tensor) -> torch.Tensor:
        return x.reshape(-1, x.shape[-1]).index_select(0, self.index)

    def unpack(self, rows: torch.Tensor) -> torch.Tensor:
        b, n = self.shape
        if self.inverse is not None:
            return torch.cat([rows, rows.new_zeros(1, rows.shape[-1])]).index_select(0, self.inverse).view(b, n, -1)
        return rows.new_zeros(b * n, rows.shape[-1]).index_copy_(0, self.index, rows).view(b, n, -1)

    def map(self, fn, x: torch.Tensor) -> torch.Tensor:
        """``fn`` (a row-wise map) of the real tokens of x (B, N, D), zeros at the padding."""
        return self.unpack(fn(self.pack(x)))


def distinct(rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The distinct rows of ``rows`` (M, F): (D,) the index of each one's first occurrence, (M,) the one each row
    equals, so that ``rows[first][inverse]`` is ``rows``. Each row's key is a fixed random integer combination of
    its float32 bit patterns, and the keys are sorted (``torch.unique(dim=0)`` sorts M rows of F: on a training
    batch it takes longer than the projections it would save). Bits, not values: rows that differ only in an
    element far smaller than the others (cos 90 degrees, 6e-17 or 3e-16 as it was computed) would share a
    combination of their values. Integers small enough that the float64 product's every partial sum is exact, so
    that a row's key does not depend on where in the matrix it stands. Checked exactly after: rows that share a
    key and differ, and rows of another type, are told apart by ``torch.unique(dim=0)``."""
    flat = rows.detach().contiguous()
    if flat.dtype == torch.float32:
        bits = flat.view(torch.int32).double()  # (M, F) integers below 2^31
        with torch.autocast(flat.device.type, enabled=False):
            keys = (bits @ _key_weights(flat.shape[1]).to(flat.device)).long()  # (M,) exact
        unique, inverse = torch.unique(keys, return_inverse=True)
        first = _first_of(inverse, len(unique))
        if torch.equal(flat.index_select(0, first).index_select(0, inverse), flat):
            return first, inverse
    unique, inverse = torch.unique(flat, dim=0, return_inverse=True)
    return _first_of(inverse, len(unique)), inverse


def _first_of(inverse: torch.Tensor, d: int) -> torch.Tensor:
    """(D,) the first of the M rows that ``inverse`` (M,) maps to each of its ``d`` values."""
    m = len(inverse)
    first = torch.full((d,), m, dtype=torch.long, device=inverse.device)
    return first.scatter_reduce_(0, inverse, torch.arange(m, device=inverse.device), "amin")


@functools.cache
def _key_weights(width: int) -> torch.Tensor:
    """(width,) float64 integers from 1 to 2^52 / (2^31 width), so that width products of them and 32-bit integers
    sum below 2^53; the same in every process (their own generator: the global one is left alone). Rows whose bits
    differ in one element get different keys."""
    top = max(2, 2 ** 52 // (2 ** 31 * width))
    return torch.randint(1, top, (width,), generator=torch.Generator().manual_seed(width)).double()


def map_distinct(fn, x: torch.Tensor, rows: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
    """``fn`` (a row-wise map) of x (..., F), run once per distinct row (``rows``: ``distinct`` of x's rows, when
    the caller has it): the planner's per-view and per-node features are data, and a batch of rollouts repeats
    them (a view at every step it is seen from, a node at every step it is known, and the views with no object,
    two thirds of them, all alike), so the feature projections see about a sixth of their rows. The same values
    (each row through the same map), and the same gradients of ``fn``'s parameters (the rows that are alike have
    the same inputs). ``x`` is data: with a gradient of its own it goes through ``fn`` whole."""
    if x.requires_grad:
        return fn(x)
    flat = x.reshape(-1, x.shape[-1])
    first, inverse = distinct(flat) if rows is None else rows
    out = fn(flat.index_select(0, first)).index_select(0, inverse)
    return out.view(*x.shape[:-1], out.shape[-1])


class FastDropout(nn.Module):
    """Dropout (inverted, as ``nn.Dropout``) whose mask comes from 64-bit random integers cut into four 15-bit
    draws: one call of the generator per four elements, where ``nn.Dropout`` makes one per element, which is most
    of its time on a CPU. ``p`` is rounded to a multiple of 1 / 32768."""

    def __init__(self, p: float):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = p

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        n = x.numel()
        draws = torch.empty((n + 3) // 4, dtype=torch.int64, device=x.device).random_()
        # random_() fills [0, 2^63): the sign bit of the top 16-bit lane is always 0, so each lane keeps 15 bits.
        draws = draws.view(torch.int16)[:n].view(x.shape).bitwise_and_(0x7FFF)
        keep = (draws >= round(self.p * 32768)).to(x.dtype)
        return x * keep.mul_(1.0 / (1.0 - self.p))


def grid_rows(m: int) -> int:
    """The smallest size >= m of the form k * 2^j with 8 <= k < 16 (any m below 16): at most 1/8 more rows,
    and 8 sizes per doubling."""
    step = 1 << max(0, (m - 1).bit_length() - 4)
    return -(-m // step) * step


def on_grid_rows(fn, x: torch.Tensor) -> torch.Tensor:
    """``fn`` (a row-wise map) of ``x``; under autocast, with the rows (every dim but the last, flattened) cast to
    the autocast type, zero-padded to ``grid_rows`` and cut back after: the same values, in few matrix shapes (the
    padded rows' gradients are 0). Casting before padding copies half the bytes, and a chain of maps (the FFN) pads
    and cuts once, not at each of its products."""
    if not torch.is_autocast_enabled(x.device.type):
        return fn(x)
    flat = x.reshape(-1, x.shape[-1])
    m = flat.shape[0]
    pad = grid_rows(m) - m
    if pad:
        flat = flat.to(torch.get_autocast_dtype(x.device.type))
        flat = torch.cat([flat, flat.new_zeros(pad, flat.shape[1])])
    out = fn(flat)
    return (out[:m] if pad else out).reshape(*x.shape[:-1], out.shape[-1])


def padded_linear(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None = None) -> torch.Tensor:
    """``F.linear`` through ``on_grid_rows``."""
    return on_grid_rows(lambda rows: F.linear(rows, weight, bias), x)


class Linear(nn.Linear):
    """``nn.Linear`` (the same parameters) through ``padded_linear``."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return padded_linear(x, self.weight, self.bias)
