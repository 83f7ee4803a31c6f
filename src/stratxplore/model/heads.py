import torch
from torch import nn

from .packing import FastDropout, Linear


def ffn(hidden: int, out: int, dropout: float = 0.1, inputs: int | None = None) -> nn.Sequential:
    """The 2-layer FFN every head uses (``inputs`` features in, ``hidden`` by default)."""
    return nn.Sequential(Linear(inputs or hidden, hidden), nn.GELU(), FastDropout(dropout), nn.LayerNorm(hidden),
                         Linear(hidden, out))


class DynamicFusion(nn.Module):
    """DUET's dynamic fusion: a learned gate from the two stop tokens weights global against local scores;
    a node that is not a candidate takes the local score of the candidate its route starts with."""

    def __init__(self, hidden: int):
        super().__init__()
        self.gate = nn.Sequential(Linear(2 * hidden, hidden), nn.GELU(), Linear(hidden, 1))

    def forward(self, g_stop, l_stop, global_logits, local_logits, first_hop):
        """g_stop, l_stop (B, H); global_logits (B, N) (index 0 = stop); local_logits (B, 1 + C) (index 0 = stop);
        first_hop (B, N): index into local_logits of each node's first hop (0 for stop). -> (B, N), (B, 1)."""
        sigma = torch.sigmoid(self.gate(torch.cat([g_stop, l_stop], -1)))  # (B, 1)
        local = torch.gather(local_logits, 1, first_hop)
        return sigma * global_logits + (1 - sigma) * local, sigma
