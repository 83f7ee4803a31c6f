"""Global branch: a cross-modal transformer over the agent's topological graph.

Token 0 is the stop token; the others are the visited nodes and the frontiers seen so far. Node embedding =
projected node feature + pose embedding (relative heading and elevation as cos/sin, straight-line distance; with
``geometry`` also DUET's known-route distance and hop count from the agent and a current-node flag) + step
embedding (the step a node was visited at, 0 for frontiers) + a type embedding. Graph-aware self-attention (GASA)
adds to the attention logits a learned function of the pairwise shortest-path distance in the agent's graph.
"""

import torch
from torch import nn

from .config import ModelConfig
from .layers import CrossModalLayer
from .packing import Instructions, Linear, map_distinct


class GlobalPlanner(nn.Module):
    def __init__(self, config: ModelConfig):
        super().__init__()
        h = config.hidden
        self.feat = nn.Sequential(Linear(config.feature_dim, h), nn.LayerNorm(h))
        self.pose = nn.Sequential(Linear(config.pose_dim, h), nn.LayerNorm(h))
        self.step = nn.Embedding(config.step_embeddings + 2, h)
        self.kind = nn.Embedding(3, h)  # stop, visited, frontier
        self.gasa = nn.Sequential(Linear(1, config.heads), nn.Tanh(), Linear(config.heads, config.heads))
        self.layers = nn.ModuleList(CrossModalLayer(h, config.heads, config.dropout)
                                    for _ in range(config.global_layers))
        self.step_embeddings = config.step_embeddings

    def forward(self, feats, pose, step, kind, mask, dist, words: Instructions):
        """feats (B, N, F), pose (B, N, 5 or 8), step (B, N), kind (B, N), mask (B, N), dist (B, N, N) metres,
        ``words`` the rows' instructions -> G (B, N, H)."""
        visited_at = self.step(step.clamp(max=self.step_embeddings + 1))
        x = map_distinct(self.feat, feats) + self.pose(pose) + visited_at + self.kind(kind)
        bias = self.graph_bias(dist)  # (B, heads, N, N)
        for layer in self.layers:
            x = layer(x, mask, words, bias)
        return x

    def graph_bias(self, dist):
        """GASA's bias, ``gasa`` applied to each pairwise distance (B, N, N) -> (B, heads, N, N). Computed in
        float32 as a broadcast product: as a matrix product its inner size of 1 (and 4) is the slowest shape a
        CPU's bfloat16 kernels meet, over B * N * N rows."""
        first, _, second = self.gasa
        with torch.autocast(dist.device.type, enabled=False):
            h = torch.tanh(dist.float()[..., None] / 10.0 * first.weight[:, 0] + first.bias)  # (B, N, N, heads)
            return (h @ second.weight.T + second.bias).permute(0, 3, 1, 2)
