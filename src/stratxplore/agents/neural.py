"""The neural planner as a policy: it keeps each episode's topological map, reads the planner's fused scores over
the map's nodes, and goes to the best one (a frontier further away is reached by its known route)."""

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from ..data.tokenizer import WordPieceTokenizer
from ..env.batch import Observation
from ..env.graph import NavGraph
from .neural_state import TopoMap, collate
from .policy import PolicyOutput

MAX_TEXT = 80


class NeuralPolicy:
    name = "neural"

    def __init__(self, model, views, graphs: Mapping[str, NavGraph], tokenizer: WordPieceTokenizer | None = None,
                 bev=None):
        """``views(scan, viewpoint) -> (36, F)`` gives view features (``ObjectObservations.views`` or a store);
        ``bev(scan, node, heading) -> (features, positions)`` the grid cells when the local branch is BEV."""
        self.model, self.views, self.graphs, self.bev = model, views, graphs, bev
        self.tokenizer = tokenizer or WordPieceTokenizer()
        self.maps: dict[str, TopoMap] = {}
        self._ids: dict[str, list[int]] = {}

    def reset(self, observations: Sequence[Observation]) -> None:
        self.maps = {o.instr_id: TopoMap() for o in observations}
        for o in observations:
            if o.instr_id not in self._ids:
                self._ids[o.instr_id] = self.tokenizer.encode(o.episode.instruction, MAX_TEXT)

    def observe(self, observations: Sequence[Observation]) -> list[np.ndarray]:
        """Add this step's observations to the maps; returns their view features."""
        views = [self.views(o.scan, o.viewpoint) for o in observations]
        for o, v in zip(observations, views):
            self.maps[o.instr_id].update(o, v, self.graphs[o.scan].points[o.node])
        return views

    def inputs(self, observations: Sequence[Observation]) -> dict:
        """Update the maps with this step's observations and build the planner's input tensors."""
        views = self.observe(observations)
        maps = [self.maps[o.instr_id] for o in observations]
        context = None
        if self.bev is not None:
            context = [self.bev(o.scan, o.node, o.heading) for o in observations]
        cfg = self.model.config
        batch = collate(maps, observations, views, [self._ids[o.instr_id] for o in observations], cfg.feature_dim,
                        context)
        batch["text_keys"] = [o.instr_id for o in observations]
        return batch

    def decode(self, observations: Sequence[Observation], batch: dict, out: dict) -> list[PolicyOutput]:
        probs = torch.softmax(out["logits"], -1).detach().numpy()
        conf = out["confidence"].detach().numpy()
        results = []
        for i, o in enumerate(observations):
            n = len(o.candidates)
            target = int(np.argmax(probs[i]))
            scores = probs[i][batch["cand_node"][i, :n].numpy()] if n else np.zeros(0)
            scores = scores / scores.sum() if scores.sum() > 0 else np.full(n, 1.0 / max(n, 1))
            m = self.maps[o.instr_id]
            choice = None if target == 0 else m.route(o.viewpoint, m.nodes[target - 1])
            results.append(PolicyOutput(scores, conf[i, :n].astype(float), target == 0, choice))
        return results

    def evaluate(self, observations: Sequence[Observation]) -> list[PolicyOutput]:
        active = [o for o in observations if not o.done]
        outputs = {}
        if active:
            self.model.eval()
            with torch.no_grad():
                batch = self.inputs(active)
                outputs = dict(zip([o.instr_id for o in active], self.decode(active, batch, self.model(batch))))
        return [outputs.get(o.instr_id, PolicyOutput(np.zeros(0), np.zeros(0), True)) for o in observations]
