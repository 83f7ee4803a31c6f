"""The training loop: imitation learning on R2R train, validation, TensorBoard, atomic checkpoints, exact resume,
and several processes (``torchrun``) through the same code: each process rolls out its shard of every batch and
the gradients are averaged with ``torch.distributed`` (gloo on CPU, nccl on GPU) before each update."""

import json
import os
import random
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ..agents.neural import NeuralPolicy
from ..agents.policy import PolicyAgent
from ..data.source import DataSource
from ..env.graph import GraphStore
from ..env.tasks import load_task
from ..eval.evaluate import evaluate
from ..eval.runner import run_agent
from ..model import StratXplorePlanner
from ..data.io import atomic_write
from .checkpoint import (load_checkpoint, load_matching_weights, load_weights, rng_state, save_checkpoint, save_weights,
                         set_rng_state)
from .config import TrainConfig, dump_config
from .imitation import imitation_loss


def distributed() -> tuple[int, int]:
    """(rank, world size), initialising torch.distributed when launched by torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not torch.distributed.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        torch.distributed.init_process_group(backend)
    return (torch.distributed.get_rank() if world > 1 else 0), world


def average_gradients(model, world: int) -> None:
    if world == 1:
        return
    for p in model.parameters():
        if p.grad is not None:
            torch.distributed.all_reduce(p.grad)
            p.grad /= world


def rank_state_path(checkpoint: Path, rank: int) -> Path:
    return checkpoint.with_name(f"{checkpoint.stem}.rank{rank}.rng")


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def make_views(config: TrainConfig, source: DataSource):
    from ..features.embeddings import make_embedder
    from ..features.provider import ObjectObservations

    observations = ObjectObservations(source, make_embedder(config.embedding))
    return observations


def make_bev(config: TrainConfig, source: DataSource, graphs, observations):
    """The BEV local-branch context when the model asks for it, else None (the panorama)."""
    if config.model.local_branch != "bev":
        return None
    from ..features.scene import BEVContext, SceneObjects

    return BEVContext(SceneObjects(source, graphs), observations.embedder)


class Trainer:
    def __init__(self, config: TrainConfig, out: str | Path, source: DataSource | None = None,
                 resume: bool = False, progress: bool = True, observations=None, init: str | Path | None = None):
        """``init``: a checkpoint (e.g. pre-training's) whose matching weights start this run."""
        self.config, self.out, self.progress = config, Path(out), progress
        self.rank, self.world = distributed()
        seed_everything(config.seed + self.rank)
        self.source = source or DataSource.resolve()
        self.graphs = GraphStore(self.source)
        self.observations = observations or make_views(config, self.source)
        self.model = StratXplorePlanner(config.model)
        trainable = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(trainable, lr=config.lr, weight_decay=config.weight_decay)
        warmup = max(1, config.warmup_steps)
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, lambda s: min(1.0, (s + 1) / warmup))
        self.bev = make_bev(config, self.source, self.graphs, self.observations)
        self.policy = NeuralPolicy(self.model, self.observations.views, self.graphs, bev=self.bev)
        self.rollout_rng = random.Random(config.seed + self.rank)
        self.state = {"epoch": 0, "batch": 0, "step": 0, "best": -1.0, "history": []}
        self.out.mkdir(parents=True, exist_ok=True)
        if resume and (self.out / "last.pt").is_file():
            ckpt = load_checkpoint(self.out / "last.pt", config)
            load_weights(self.model, ckpt)
            self.optimizer.load_state_dict(ckpt["optimizer"])
            self.scheduler.load_state_dict(ckpt["scheduler"])
            self.state = ckpt["progress"]
            mine = torch.load(rank_state_path(self.out / "last.pt", self.rank), weights_only=False)
            set_rng_state(mine["rng"])
            self.rollout_rng.setstate(mine["rollout"])
        else:
            if init is not None:
                load_matching_weights(self.model, load_checkpoint(init))
            if self.rank == 0:
                (self.out / "config.yaml").write_text(dump_config(config))
        episodes = load_task("r2r", config.train_split, self.source, self.graphs)
        self.episodes = episodes
        self._writer = None

    @property
    def writer(self):
        if self._writer is None and self.rank == 0:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(str(self.out / "tb"))
        return self._writer

    def epoch_order(self, epoch: int) -> list:
        order = list(self.episodes)
        random.Random(self.config.seed * 1000 + epoch).shuffle(order)
        return order[: self.config.train_episodes] if self.config.train_episodes else order

    def teacher_prob(self, epoch: int) -> float:
        start, end = self.config.teacher_prob
        return start if self.config.epochs <= 1 else start + (end - start) * epoch / (self.config.epochs - 1)

    def train(self, max_batches: int | None = None) -> dict:
        """Train to ``config.epochs`` (or stop after ``max_batches`` more batches, for tests); returns the state."""
        cfg, done_now = self.config, 0
        while self.state["epoch"] < cfg.epochs:
            epoch = self.state["epoch"]
            order = self.epoch_order(epoch)
            per_batch = cfg.batch_size * self.world
            n_batches = len(order) // per_batch
            bar = tqdm(total=n_batches, initial=self.state["batch"], desc=f"epoch {epoch}", unit="batch",
                       disable=not self.progress or self.rank != 0)
            while self.state["batch"] < n_batches:
                if max_batches is not None and done_now >= max_batches:
                    bar.close()
                    return self.state
                b = self.state["batch"]
                shard = order[b * per_batch:(b + 1) * per_batch][self.rank::self.world]
                stats = self.train_step(shard, self.teacher_prob(epoch))
                self.state["batch"] += 1
                self.state["step"] += 1
                done_now += 1
                bar.update(1)
                bar.set_postfix(loss=f"{stats['loss']:.3f}", acc=f"{stats['accuracy']:.2f}")
                if self.rank == 0 and self.state["step"] % cfg.log_every == 0:
                    for k, v in stats.items():
                        self.writer.add_scalar(f"train/{k}", v, self.state["step"])
                    self.writer.add_scalar("train/lr", self.scheduler.get_last_lr()[0], self.state["step"])
                if self.state["step"] % cfg.checkpoint_every == 0:
                    self.save("last.pt")
            bar.close()
            metrics = self.validate()
            self.state["epoch"] += 1
            self.state["batch"] = 0
            self.state["history"].append({"epoch": epoch, **metrics})
            score = metrics.get("val_unseen_sr", 0.0) + metrics.get("val_unseen_spl", 0.0)
            improved = score > self.state["best"]
            if improved:  # before last.pt is written: a resumed run must know the best so far
                self.state["best"] = score
            self.save("last.pt")
            if improved:
                self.save("best.pt")
                if self.rank == 0:  # weights only, small enough to share: what `stratxplore run` needs
                    save_weights(self.out / "best.weights.pt", self.config, self.model, metrics)
        return self.state

    def train_step(self, episodes, teacher_prob: float) -> dict:
        self.model.train()
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.config.bf16):
            loss, stats = imitation_loss(self.policy, episodes, self.graphs, max_steps=self.config.max_steps,
                                         teacher_prob=teacher_prob, loss_lambda=self.config.loss_lambda,
                                         d_max=self.config.d_max, rng=self.rollout_rng)
        self.update(loss)
        return stats

    def update(self, loss: torch.Tensor) -> None:
        """One optimisation step: gradients averaged over the processes, clipped, then applied."""
        self.optimizer.zero_grad()
        loss.backward()
        average_gradients(self.model, self.world)
        torch.nn.utils.clip_grad_norm_(self.model.parameters(), 5.0)
        self.optimizer.step()
        self.scheduler.step()

    def validate(self) -> dict:
        if self.rank != 0:
            return {}
        metrics = {}
        for split in self.config.val_splits:
            episodes = load_task("r2r", split, self.source, self.graphs)
            if self.config.val_episodes:
                episodes = episodes[: self.config.val_episodes]
            agent = PolicyAgent(NeuralPolicy(self.model, self.observations.views, self.graphs, bev=self.bev))
            summary = evaluate(run_agent(agent, episodes, self.graphs, max_steps=self.config.max_steps,
                                         progress=self.progress), episodes, self.graphs).summary
            for k in ("sr", "spl", "ne", "tl", "ndtw"):
                metrics[f"{split}_{k}"] = summary[k]
                if self.writer:
                    self.writer.add_scalar(f"{split}/{k}", summary[k], self.state["step"])
        if metrics:
            (self.out / "val_history.json").write_text(json.dumps(self.state["history"] + [metrics], indent=2))
        return metrics

    def save(self, name: str) -> None:
        """Rank 0 writes the checkpoint; every rank writes its own random states beside it (no collective, so a
        save on one rank only cannot hang)."""
        path = self.out / name
        rng = {"rng": rng_state(), "rollout": self.rollout_rng.getstate()}
        atomic_write(rank_state_path(path, self.rank), lambda f: torch.save(rng, f), binary=True)
        if self.rank == 0:
            save_checkpoint(path, self.config, self.model, self.optimizer, self.scheduler, self.state,
                            {"saved_at": time.time(), "world": self.world})
