"""The StratXplore planner (exploitation half): text encoder, global and local branches, fusion and heads.

Inputs are a dict of tensors built by ``agents.neural_state`` (shapes below); outputs:
- ``logits`` (B, N): fused scores over the agent's graph nodes, index 0 = stop, -inf where not allowed;
- ``global_logits`` (B, N), ``local_logits`` (B, 1 + C): each branch's own scores (masked alike; 0 = stop);
- ``confidence`` (B, C): recovery confidence S_conf = sigmoid(FFN_c(C_t)) per candidate (``confidence_input``:
  C_t alone, the paper's, or with the global states of the candidate's node and of the stop token; what the head
  read is ``confidence_input`` (B, C, H or 3H), so that the head can be trained alone on a frozen planner);
- ``deviation`` (B, N, 3): on track / deviated / recovering, per node (meaningful on visited nodes; with
  ``pretraining`` only);
- ``global``, ``local`` hidden states for the pre-training heads (``local`` at the stop and candidate tokens
  only, unless ``pretraining``).
"""

import torch
from torch import nn

from .config import ModelConfig
from .global_planner import GlobalPlanner
from .heads import DynamicFusion, ffn
from .local_planner import LocalPlanner
from .packing import FastDropout, Instructions, Linear, distinct
from .text_encoder import TextEncoder


class StratXplorePlanner(nn.Module):
    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config
        h = config.hidden
        self.text = TextEncoder(config)
        self.feature_drop = FastDropout(config.feature_dropout)
        self.global_planner = GlobalPlanner(config)
        self.local_planner = LocalPlanner(config)
        self.global_score = ffn(h, 1, config.dropout)
        self.local_score = ffn(h, 1, config.dropout)
        self.fusion = DynamicFusion(h)
        self.confidence = ffn(h, 1, config.dropout, inputs=h if config.confidence_input == "local" else 3 * h)
        self.deviation = ffn(h, 3, config.dropout)
        # Pre-training heads.
        # MLM decodes with the text encoder's word embeddings (tied, as in BERT): no 30522 x 384 matrix of its own.
        self.mlm = nn.Sequential(Linear(config.text_dim, config.text_dim), nn.GELU(), nn.LayerNorm(config.text_dim))
        self.mlm_bias = nn.Parameter(torch.zeros(config.vocab_size))
        self.mlm_fuse = nn.MultiheadAttention(config.text_dim, 4, batch_first=True, kdim=h, vdim=h)
        self.mrc = ffn(h, config.mrc_classes, config.dropout) if config.mrc_classes else None
        self.og = Linear(config.og_dim, h) if config.og_dim else None

    def forward(self, batch: dict, pretraining: bool = False, words: Instructions | None = None) -> dict:
        """``pretraining``: also what only pre-training reads, the local branch's states at its context tokens
        (MRC) and the deviation logits (DP). The policy's heads read only the stop and candidate tokens (the first
        1 + C), so otherwise the last local layer updates only those: the same outputs, at a fraction of the cost
        (about 5 tokens instead of 41). ``words``: the rows' instructions, from ``instructions`` over a batch that
        this one is a part of (then ``batch``'s own text is not read)."""
        words = self.instructions(batch) if words is None else words
        node_feats, local_feats = self.environment_dropout(batch["node_feats"], batch["local_feats"])
        g = self.global_planner(node_feats, batch["node_pose"], batch["node_step"], batch["node_kind"],
                                batch["node_mask"], batch["node_dist"], words)  # (B, N, H)
        queries = None if pretraining else 1 + batch["cand_mask"].shape[1]
        loc = self.local_planner(local_feats, batch["local_angle"], batch["local_kind"],
                                 batch["local_mask"], words, batch.get("local_step"), queries)  # (B, T or 1 + C, H)
        cand = torch.gather(loc, 1, batch["cand_token"].unsqueeze(-1).expand(-1, -1, loc.shape[-1]))  # (B, C, H)
        global_logits = self.global_score(g).squeeze(-1)  # (B, N)
        local_logits = torch.cat([self.local_score(loc[:, :1]), self.local_score(cand)], 1).squeeze(-1)  # (B, 1+C)
        local_logits = local_logits.masked_fill(~torch.cat([torch.ones_like(batch["cand_mask"][:, :1]),
                                                            batch["cand_mask"]], 1), float("-inf"))
        fused, sigma = self.fusion(g[:, 0], loc[:, 0], global_logits, local_logits, batch["first_hop"])
        fused = fused.masked_fill(~batch["node_allowed"], float("-inf"))
        # Each branch's own scores, masked as the fused ones are (after the fusion, which needs them finite).
        global_logits = global_logits.masked_fill(~batch["node_allowed"], float("-inf"))
        conf_in = cand
        if self.config.confidence_input == "local+global":
            at_node = torch.gather(g, 1, batch["cand_node"].unsqueeze(-1).expand(-1, -1, g.shape[-1]))  # (B, C, H)
            conf_in = torch.cat([cand, at_node, g[:, :1].expand_as(cand)], -1)  # (B, C, 3H)
        conf_logits = self.confidence(conf_in).squeeze(-1)  # (B, C)
        out = {"logits": fused, "global_logits": global_logits, "local_logits": local_logits, "fusion": sigma,
               "confidence": torch.sigmoid(conf_logits), "confidence_logits": conf_logits,
               "confidence_input": conf_in, "global": g, "local": loc}
        if pretraining:
            out["deviation"] = self.deviation(g)
        return out

    def instructions(self, batch: dict) -> Instructions:
        """The batch's instructions, each distinct one encoded once (the rows of one episode share it)."""
        ids, mask, index = distinct_rows(batch["text_ids"], batch["text_mask"])
        return Instructions(self.text(ids, mask), mask, index)  # text (U, L, H)

    def environment_dropout(self, node_feats: torch.Tensor, local_feats: torch.Tensor):
        """(B, N, F), (B, T, F) with the same channels of a row dropped in both (``feature_dropout``, training
        only): per-element dropout would average out over a row's 36 views; one mask per row changes what every
        object of the decision looks like at once, as another house would."""
        if not self.training or self.feature_drop.p == 0.0:
            return node_feats, local_feats
        keep = self.feature_drop(node_feats.new_ones(node_feats.shape[0], 1, node_feats.shape[-1]))  # (B, 1, F)
        return node_feats * keep, local_feats * keep

    def og_logits(self, node_state: torch.Tensor, objects: torch.Tensor) -> torch.Tensor:
        """Object grounding: score each object (its name embedding, (B, K, og_dim)) against the global output
        at the agent's node (B, H). -> (B, K)."""
        return (self.og(objects) * node_state[:, None]).sum(-1) / node_state.shape[-1] ** 0.5

    def mlm_logits(self, ids, mask, graph, graph_mask) -> torch.Tensor:
        """Masked-language-model scores: the text encoder's outputs attend to the graph tokens, then a vocabulary
        head. (B, L) -> (B, L, vocab)."""
        tokens = self.text.encode_tokens(ids, mask)
        fused = self.mlm_fuse(tokens, graph, graph, key_padding_mask=~graph_mask, need_weights=False)[0]
        words = self.text.bert.embeddings.word_embeddings.weight  # (vocab, text_dim)
        return self.mlm(tokens + fused) @ words.T + self.mlm_bias


def distinct_rows(ids: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The distinct instructions of a batch: (U, L) ids and mask, and (B,) the index of each row's."""
    first, index = distinct(torch.cat([ids, mask.long()], 1))
    return ids[first], mask[first], index
