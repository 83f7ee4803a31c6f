"""Pre-training on offline expert paths (R2R train) with a configurable mix of tasks.

- SAP, single-step action prediction: follow the reference path for a random number of moves; predict the next
  reference node (or stop at the end) from the fused scores.
- MLM, masked language modelling: 15% of the instruction's tokens masked (80% [MASK], 10% random, 10% kept); the
  text encoder's outputs attend to the graph, and a head tied to the word embeddings predicts them.
- MRC, masked region classification: up to 3 panorama views with objects are hidden from the local branch; predict
  the distribution of object classes (area-weighted) each showed.
- DP, deviation prediction: walk a perturbed reference path (``perturb.py``); label every visited node on track,
  deviated or recovering; where the walk ends (often off course), the recovery confidence learns its target too.
- OG, object grounding (optional, REVERIE): walk a REVERIE path to its goal and pick the target among the objects
  annotated there, scored against the global output at the agent's node (needs ``model.og_dim``).
Each batch draws one task with probability proportional to ``pretrain_tasks``.
"""

import random

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from ..data.tokenizer import MASK_ID
from ..env.batch import BatchEnv
from ..recovery.targets import DEVIATED, ON_TRACK, RECOVERING, deviation_label_codes
from .checkpoint import python_rng, restore_python_rng
from .imitation import confidence_loss
from .perturb import kind_distribution, perturb_path
from .teacher import confidence_labels
from .trainer import Trainer


def deviation_classes(labels: list[int], swapped: bool = False) -> list[int]:
    """The classes DP's head learns for path labels: the paper's (on track 0, deviated 1, recovering 2), or the
    released code's, which swaps 1 and 2."""
    names = deviation_label_codes(swapped)
    codes = {ON_TRACK: names["on_track"], DEVIATED: names["deviated"], RECOVERING: names["recovering"]}
    return [codes[y] for y in labels]


class Pretrainer(Trainer):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        vocab = self.observations.vocab
        if self.model.config.mrc_classes not in (0, len(vocab.names)) and self.config.pretrain.tasks.get("mrc"):
            raise ValueError(f"model.mrc_classes is {self.model.config.mrc_classes}, the object vocabulary has "
                             f"{len(vocab.names)} names")
        self.task_rng = random.Random(self.config.seed + 17 * (self.rank + 1))
        if "task" in self.resumed_own_rng:
            self.task_rng.setstate(restore_python_rng(self.resumed_own_rng["task"]))
        self.kinds: list = []

    def own_rng(self) -> dict:
        return {"task": python_rng(self.task_rng.getstate())}

    def total_steps(self) -> int:
        return self.config.pretrain.steps

    def train(self, max_batches: int | None = None) -> dict:
        cfg = self.config
        tasks = [t for t, w in cfg.pretrain.tasks.items() if w > 0]
        for task, head in (("mrc", self.model.mrc), ("og", self.model.og)):
            if task in tasks and head is None:
                raise ValueError(f"pre-training task {task!r} needs its head: set model.mrc_classes / model.og_dim")
        unknown = set(tasks) - {"mlm", "sap", "mrc", "dp", "og"}
        if unknown:
            raise ValueError(f"unknown pre-training tasks {sorted(unknown)}")
        weights = [cfg.pretrain.tasks[t] for t in tasks]
        self.state.setdefault("losses", {t: [] for t in tasks})
        bar = tqdm(total=cfg.pretrain.steps, initial=self.state["step"], desc="pretrain", unit="batch",
                   disable=not self.progress or self.rank != 0)
        done = 0
        order = self.epoch_order(0)
        while self.state["step"] < cfg.pretrain.steps and (max_batches is None or done < max_batches):
            step = self.state["step"]
            task = self.task_rng.choices(tasks, weights)[0]
            start = (step * cfg.optim.batch_size * self.world) % max(1, len(order) - cfg.optim.batch_size * self.world)
            shard = order[start:start + cfg.optim.batch_size * self.world][self.rank::self.world]
            self.model.train()
            loss = getattr(self, f"_{task}")(shard)
            self.update(loss)
            self.state["losses"][task].append(loss.item())
            self.state["step"] += 1
            done += 1
            bar.update(1)
            bar.set_postfix(task=task, loss=f"{loss.item():.3f}")
            if self.rank == 0 and self.writer is not None:
                self.writer.add_scalar(f"pretrain/{task}", loss.item(), self.state["step"])
            if self.state["step"] % cfg.runtime.checkpoint_every == 0:
                self.save("last.pt")
        bar.close()
        self.save("last.pt")
        return {"steps": self.state["step"], "perturbations": kind_distribution(self.kinds),
                "mean_loss_first_last": {t: (float(np.mean(v[:10])), float(np.mean(v[-10:]))) if v else None
                                         for t, v in self.state["losses"].items()}}

    # --- batches ---------------------------------------------------------------------------------------------

    def _walk(self, episodes, routes):
        """Walk each episode along its route (node indices, start first); the maps follow. Returns the last
        observations and the planner's inputs there."""
        env = BatchEnv(self.graphs)
        obs = env.reset(episodes)
        self.policy.reset(obs)
        for k in range(1, max(len(r) for r in routes)):
            self.policy.observe([o for o in obs if not o.done])
            actions = []
            for o, r, ep in zip(obs, routes, episodes):
                actions.append(self.graphs[ep.scan].ids[r[k]] if k < len(r) and not o.done else None)
            obs = env.step(actions)
        return obs, self.policy.inputs(obs)

    def _prefixes(self, episodes):
        routes, nexts = [], []
        for ep in episodes:
            g = self.graphs[ep.scan]
            path = [g.node(v) for v in ep.path]
            k = self.task_rng.randrange(len(path))
            routes.append(path[:k + 1])
            nexts.append(path[k + 1] if k + 1 < len(path) else None)
        return routes, nexts

    def _sap(self, episodes):
        routes, nexts = self._prefixes(episodes)
        obs, batch = self._walk(episodes, routes)
        out = self.model(batch, pretraining=True)
        index = [self.policy.maps[o.instr_id].index for o in obs]
        target = torch.tensor([0 if nxt is None else index[i][self.graphs[o.scan].ids[nxt]] + 1
                               for i, (o, nxt) in enumerate(zip(obs, nexts))], device=self.device)
        return F.cross_entropy(out["logits"], target)

    def _mlm(self, episodes):
        routes, _ = self._prefixes(episodes)
        obs, batch = self._walk(episodes, routes)
        out = self.model(batch, pretraining=True)
        ids, mask = batch["text_ids"], batch["text_mask"]
        special = (ids == 101) | (ids == 102) | ~mask
        ids, mask, special = ids.cpu(), mask.cpu(), special.cpu()  # masking draws from a CPU generator
        chosen = (torch.rand(ids.shape, generator=self._gen()) < 0.15) & ~special
        chosen[0, 1] |= not chosen.any()  # at least one token
        masked = ids.clone()
        roll = torch.rand(ids.shape, generator=self._gen())
        masked[chosen & (roll < 0.8)] = MASK_ID
        swap = chosen & (roll >= 0.8) & (roll < 0.9)
        masked[swap] = torch.randint(1000, self.model.config.vocab_size, (int(swap.sum()),), generator=self._gen())
        logits = self.model.mlm_logits(masked.to(self.device), mask.to(self.device), out["global"], batch["node_mask"])
        return F.cross_entropy(logits[chosen.to(self.device)], ids[chosen].to(self.device))

    def _mrc(self, episodes):
        routes, _ = self._prefixes(episodes)
        obs, batch = self._walk(episodes, routes)
        vocab, objects = self.observations.vocab, self.observations.objects
        tokens, targets = [], []
        for i, o in enumerate(obs):
            hist = np.zeros((36, len(vocab.names)))
            for ob in objects.get((o.scan, o.viewpoint), []):
                np.add.at(hist, (ob.views, vocab.rows[ob.name]), ob.boxes[:, 2] * ob.boxes[:, 3])
            seen = np.flatnonzero(hist.sum(1) > 0)
            for v in self.task_rng.sample(list(seen), min(3, len(seen))):
                t = 1 + len(o.candidates) + v
                batch["local_feats"][i, t] = 0.0
                tokens.append((i, t))
                targets.append(hist[v] / hist[v].sum())
        if not tokens:
            return self._sap(episodes)
        out = self.model(batch, pretraining=True)
        idx = torch.tensor(tokens, device=self.device)
        logits = self.model.mrc(out["local"][idx[:, 0], idx[:, 1]])
        target = torch.from_numpy(np.array(targets, np.float32)).to(self.device)
        return -(target * F.log_softmax(logits, -1)).sum(-1).mean()

    def _dp(self, episodes):
        routes, labels = [], []
        swapped = self.config.loss.deviation_labels == "swapped"
        for ep in episodes:
            g = self.graphs[ep.scan]
            path = [g.node(v) for v in ep.path]
            p = perturb_path(g, path, self.task_rng)
            self.kinds.append(p)
            routes.append(p.route if p else path)
            labels.append(deviation_classes(p.labels if p else [ON_TRACK] * len(path), swapped))
        obs, batch = self._walk(episodes, routes)
        out = self.model(batch, pretraining=True)
        logits, target = [], []
        for i, (o, r, lab) in enumerate(zip(obs, routes, labels)):
            m = self.policy.maps[o.instr_id]
            by_node = {}
            for node, y in zip(r, lab):
                by_node[self.graphs[o.scan].ids[node]] = y  # the latest label of a node walked twice
            for v, y in by_node.items():
                logits.append(out["deviation"][i, m.index[v] + 1])
                target.append(y)
        deviation = F.cross_entropy(torch.stack(logits), torch.tensor(target, device=self.device))
        # Where the detour leaves the agent, often off course: what the recovery confidence must learn to see.
        refs = {ep.instr_id: [self.graphs[ep.scan].node(v) for v in ep.path] for ep in episodes}
        walked = {o.instr_id: set(r) for o, r in zip(obs, routes)}
        conf_target = confidence_labels(obs, self.graphs, refs, walked, batch["cand_mask"].shape[1],
                                        self.config.loss.confidence_target, self.config.loss.d_max)
        return deviation + confidence_loss(out, batch, conf_target, self.config.loss.confidence_target) / len(obs)

    def _og(self, episodes):
        if not hasattr(self, "_reverie"):
            from ..data.r2r import load_reverie

            objects = self.observations.objects
            usable = [r for r in load_reverie(self.source, "train")
                      if any(o.object_id == r.object_id for o in objects.get((r.episode.scan, r.episode.goal), []))]
            random.Random(self.config.seed).shuffle(usable)
            self._reverie = usable[: self.config.train_episodes] if self.config.train_episodes else usable
        picked = [self._reverie[self.task_rng.randrange(len(self._reverie))] for _ in episodes]
        eps = [r.episode for r in picked]
        routes = [[self.graphs[e.scan].node(v) for v in e.path] for e in eps]
        obs, batch = self._walk(eps, routes)
        out = self.model(batch, pretraining=True)
        vocab = self.observations.vocab
        losses = []
        for i, (o, r) in enumerate(zip(obs, picked)):
            objs = self.observations.objects[(o.scan, o.viewpoint)]
            vectors = torch.from_numpy(vocab.vectors[[vocab.rows[ob.name] for ob in objs]])[None].to(self.device)
            here = self.policy.maps[o.instr_id].index[o.viewpoint] + 1
            logits = self.model.og_logits(out["global"][i:i + 1, here], vectors)
            target = torch.tensor([[ob.object_id for ob in objs].index(r.object_id)], device=self.device)
            losses.append(F.cross_entropy(logits, target))
        return torch.stack(losses).mean()

    def _gen(self) -> torch.Generator:
        return torch.Generator().manual_seed(self.task_rng.randrange(2**31))
