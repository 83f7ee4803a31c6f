"""The neural planner as a policy: it keeps each episode's topological map, reads the planner's fused scores over
the map's nodes, and goes to the best one (a frontier further away is reached by its known route).

View features come from the object annotations (``ObjectObservations.views``: 36 x (embedding, coverage)) or from
an HDF5 store in the DUET layout (``--features``: 36 x D, any D, e.g. a user's CLIP or ViT features).
"""

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import numpy as np
import torch

from ..data.errors import DataError
from ..data.fields import finite32
from ..data.io import read_beside, settings_file, write_beside
from ..data.r2r import Episode
from ..data.source import DataSource
from ..data.tokenizer import WordPieceTokenizer
from ..env.batch import Observation
from ..env.graph import NavGraph
from ..features.provider import ObjectObservations
from ..model.config import ModelConfig
from ..model.weights import load_planner
from .compass import opening_bias
from .mirror import mirror_rows, padded_text, swap_left_right
from .neural_state import TopoMap, collate
from .policy import PolicyOutput

MAX_TEXT = 80
Views = Callable[[str, str], np.ndarray]


def store_views(path: str | os.PathLike, feature_dim: int | None = None) -> Views:
    """``views(scan, viewpoint) -> (36, D)`` float32 read from an HDF5 store keyed ``f"{scan}_{viewpoint}"``."""
    from ..features.store import FeatureStore

    store = FeatureStore(path)
    if feature_dim is not None and store.dim != feature_dim:
        raise DataError(str(path), None, f"{store.dim}-d view features, but the planner reads {feature_dim}-d "
                        "(model.feature_dim)")
    return lambda scan, viewpoint: np.array(store.get(scan, viewpoint), dtype=np.float32)


def object_views(objects: ObjectObservations, source: DataSource, graphs, view_objects: str) -> Views:
    """The planner's view features from the object annotations: the objects listed at each viewpoint
    (``"annotated"``), or those and the objects in sight beyond them (``"sighted"``, ``features/sightlines.py``)."""
    if view_objects == "annotated":
        return objects.views
    if view_objects == "sighted":
        from ..features.sightlines import SightedObjects

        return SightedObjects(source, graphs, objects.objects, objects.vocab.rows, objects.vocab.vectors).views
    raise ValueError(f"view_objects must be 'annotated' or 'sighted', got {view_objects!r}")


def local_context(config: ModelConfig, source: DataSource, graphs, observations: ObjectObservations):
    """The local branch's context when it is not the panorama: the BEV grid's cells or one token per object;
    None for the panorama (the 36 views)."""
    if config.local_branch == "bev":
        from ..features.scene import BEVContext, SceneObjects

        return BEVContext(SceneObjects(source, graphs), observations.embedder)
    if config.local_branch == "objects":
        from ..features.object_tokens import ObjectTokens

        return ObjectTokens(observations.objects, graphs, observations.vocab.rows, observations.vocab.vectors)
    return None


class NeuralPolicy:
    name = "neural"
    episode_fields = ("maps", "stop_probability")  # per instr_id (``agents.base.save_episode``)

    def __init__(self, model, views: Views, graphs: Mapping[str, NavGraph], tokenizer: WordPieceTokenizer | None = None,
                 context=None, coverage: bool = True, step_limit: int | None = None, mirror_ensemble: bool = False,
                 opening_prior: float = 0.0):
        """``views(scan, viewpoint) -> (36, F)`` gives view features (``ObjectObservations.views`` or a store);
        ``context(scan, node, heading) -> (features, positions)`` the local tokens when the local branch is not the
        panorama (the BEV grid's cells, or one token per object);
        ``coverage``: the views' last channel is the object coverage (ours), else they are pooled by a plain mean;
        ``step_limit``: DUET's end of an episode that reaches its last action without stopping: it goes to the
        visited node where the stop probability was highest (as last scored there) and ends there.
        ``mirror_ensemble``: each step scored as it is and reflected left to right, averaged (``forward``).
        ``opening_prior``: beta of the first step's prior toward the move the instruction's opening names
        (``agents.compass``; 0: none, the paper's planner).
        Batch tensors go to the device the model is on."""
        self.check_opening_prior(opening_prior)
        self.model, self.views, self.graphs, self.context, self.coverage = model, views, graphs, context, coverage
        self.step_limit, self.mirror_ensemble, self.opening_prior = step_limit, mirror_ensemble, opening_prior
        self.tokenizer = tokenizer or WordPieceTokenizer()
        self.maps: dict[str, TopoMap] = {}
        self.stop_probability: dict[str, dict[str, float]] = {}  # per episode, per visited viewpoint
        # by instruction, not instr_id: R4R numbers its paths per split, so an instr_id of val_seen names another
        # episode of val_unseen, and one policy may run both
        self._ids: dict[str, list[int]] = {}

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, source: DataSource, graphs: Mapping[str, NavGraph], *,
                        observations: Callable[[str], ObjectObservations] | None = None,
                        features: str | os.PathLike | None = None, device: str = "cpu",
                        step_limit: int | None = None, mirror_ensemble: bool = False,
                        opening_prior: float | None = None) -> "NeuralPolicy":
        """The planner of a checkpoint or weights file (read weights-only), with its view features: ``features``
        (an HDF5 store), else the store the run was trained on, else the object annotations embedded as the run
        embedded them. ``observations(embedding)`` gives those (built here when not given); the policy keeps them
        as ``.observations`` (the recovery module reads their knowledge vectors). ``opening_prior`` None: the one
        chosen for the checkpoint and saved beside it (``load_policy_settings``), else 0."""
        if opening_prior is None:
            opening_prior = load_policy_settings(path).get("opening_prior", 0.0)
        model, state = load_planner(path, device)
        run = state["config"]
        if observations is None:
            from ..features.embeddings import make_embedder

            def observations(name):
                return ObjectObservations(source, make_embedder(name))
        objects = observations(run.get("embedding", "minilm"))
        features = features or run.get("features")
        views = (object_views(objects, source, graphs, run.get("view_objects", "annotated")) if features is None
                 else store_views(Path(features), model.config.feature_dim))
        policy = cls(model, views, graphs, context=local_context(model.config, source, graphs, objects),
                     coverage=features is None, step_limit=step_limit, mirror_ensemble=mirror_ensemble,
                     opening_prior=opening_prior)
        policy.observations = objects
        return policy

    @staticmethod
    def check_opening_prior(beta) -> None:
        # Finite as float32, the type the logits it is added to are in (1e39 would make them infinite).
        if isinstance(beta, bool) or not isinstance(beta, int | float) or not (beta >= 0 and finite32(beta)):
            raise ValueError(f"opening_prior (beta) must be a number >= 0, finite as float32, got {beta!r}")

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device

    def reset(self, observations: Sequence[Observation]) -> None:
        self.maps = {o.instr_id: TopoMap(self.coverage) for o in observations}
        self.stop_probability = {o.instr_id: {} for o in observations}
        for o in observations:
            self.text_ids(o.episode)

    def text_ids(self, episode: Episode) -> list[int]:
        """The instruction's token ids (encoded once per instruction)."""
        if episode.instruction not in self._ids:
            self._ids[episode.instruction] = self.tokenizer.encode(episode.instruction, MAX_TEXT)
        return self._ids[episode.instruction]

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
        if self.context is not None:
            context = [self.context(o.scan, o.node, o.heading) for o in observations]
        cfg = self.model.config
        batch = collate(maps, observations, views, [self.text_ids(o.episode) for o in observations], cfg, self.graphs,
                        context)
        return {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}

    def forward(self, batch: dict, instructions: Sequence[str]) -> dict:
        """The planner's outputs for ``batch``, one step of agents whose rows hold ``instructions``, with the
        ``mirror_ensemble`` and the ``opening_prior`` where they are on."""
        out = self.ensemble(batch, instructions) if self.mirror_ensemble else self.model(batch)
        if not self.opening_prior:
            return out
        c = batch["cand_mask"].shape[1]
        bias = opening_bias(batch["local_angle"][:, 1:1 + c], batch["cand_mask"], batch["local_step"],
                            instructions, self.opening_prior)  # (B, C)
        return {**out, "logits": out["logits"].float().scatter_add(1, batch["cand_node"], bias)}

    def ensemble(self, batch: dict, instructions: Sequence[str]) -> dict:
        """A test-time augmentation at the cost of a second pass: the candidates' probabilities and confidences
        are the means over the step as it is and reflected left to right (``agents.mirror``), so a turn is judged
        the same way whichever side it lies on."""
        if self.model.config.local_branch != "panorama":
            raise ValueError("the mirror ensemble reflects the panorama branch only (model.local_branch)")
        out = self.model(batch)
        text, mask = padded_text([self.tokenizer.encode(swap_left_right(t), MAX_TEXT) for t in instructions])
        reflected = self.model({**mirror_rows(batch), "text_ids": text.to(self.device),
                                "text_mask": mask.to(self.device)})
        probs = (torch.softmax(out["logits"].float(), -1) + torch.softmax(reflected["logits"].float(), -1)) / 2
        return {**out, "logits": probs.log(), "confidence": (out["confidence"] + reflected["confidence"]) / 2}

    def decode(self, observations: Sequence[Observation], batch: dict, out: dict) -> list[PolicyOutput]:
        probs = torch.softmax(out["logits"].float(), -1).detach().cpu().numpy()
        conf = out["confidence"].float().detach().cpu().numpy()
        cand_node = batch["cand_node"].cpu().numpy()
        results = []
        for i, o in enumerate(observations):
            n = len(o.candidates)
            target = int(np.argmax(probs[i]))
            scores = probs[i][cand_node[i, :n]] if n else np.zeros(0)
            scores = scores / scores.sum() if scores.sum() > 0 else np.full(n, 1.0 / max(n, 1))
            m = self.maps[o.instr_id]
            choice = m.action(o.viewpoint, target)
            stop_here = self.stop_probability[o.instr_id]
            stop_here[o.viewpoint] = float(probs[i, 0])
            if target != 0 and self.step_limit is not None and o.step >= self.step_limit - 1:
                best = max(stop_here, key=stop_here.get)
                target, choice = (0, None) if best == o.viewpoint else (target, m.route(o.viewpoint, best))
            nodes = {v: float(probs[i, k + 1]) for k, v in enumerate(m.nodes)}
            results.append(PolicyOutput(scores, conf[i, :n].astype(float), target == 0, choice, nodes,
                                        float(probs[i, 0])))
        return results

    def evaluate(self, observations: Sequence[Observation]) -> list[PolicyOutput]:
        active = [o for o in observations if not o.done]
        outputs = {}
        if active:
            self.model.eval()
            with torch.no_grad():
                batch = self.inputs(active)
                out = self.forward(batch, [o.episode.instruction for o in active])
                outputs = dict(zip([o.instr_id for o in active], self.decode(active, batch, out)))
        return [outputs.get(o.instr_id, PolicyOutput(np.zeros(0), np.zeros(0), True)) for o in observations]


# The inference options chosen for a checkpoint (``study prior``) live in its settings file (``default.settings.json``,
# section ``policy``), as its switch does: the committed planner runs with them unless told otherwise.
POLICY_FIELDS = ("opening_prior",)


def save_policy_settings(checkpoint: str | os.PathLike, opening_prior: float, **provenance) -> Path:
    """Write the planner's chosen inference options beside ``checkpoint`` (atomically), with how they were chosen."""
    NeuralPolicy.check_opening_prior(opening_prior)
    return write_beside(checkpoint, "policy", {"opening_prior": opening_prior}, **provenance)


def load_policy_settings(checkpoint: str | os.PathLike | None) -> dict:
    """The saved inference options of ``checkpoint`` ({} when none were saved), checked as ``NeuralPolicy``
    checks them."""
    settings = read_beside(checkpoint, "policy")
    unknown = set(settings) - set(POLICY_FIELDS)
    if unknown:
        raise DataError(str(settings_file(checkpoint, "policy")), "policy", f"unknown inference options "
                        f"{sorted(unknown)} (known: {', '.join(POLICY_FIELDS)})")
    try:
        NeuralPolicy.check_opening_prior(settings.get("opening_prior", 0.0))
    except ValueError as err:
        raise DataError(str(settings_file(checkpoint, "policy")), "policy", str(err)) from None
    return settings
