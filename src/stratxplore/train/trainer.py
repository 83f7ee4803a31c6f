"""The training loop: imitation learning on R2R train, validation, TensorBoard, atomic checkpoints, exact resume,
and several processes (``torchrun``) through the same code: each process rolls out its shard of every batch and
the gradients are averaged with ``torch.distributed`` (gloo on CPU, nccl on GPU) before each update."""

import json
import math
import os
import random
import shutil
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from ..agents.neural import NeuralPolicy, local_context, object_views, store_views
from ..agents.policy import PolicyAgent
from ..data.errors import DataError
from ..data.heldout import HELDOUT_SCANS
from ..data.io import atomic_write, remove_stale_temp_files, write_json_atomic
from ..data.source import DataSource
from ..env.graph import GraphStore
from ..env.tasks import fixed_sample, load_task
from ..eval.evaluate import evaluate
from ..eval.runner import run_agent
from ..features.provider import ObjectObservations
from ..model import StratXplorePlanner
from ..model.weights import held_out
from .checkpoint import (
    load_checkpoint,
    load_matching_weights,
    load_weights,
    rng_state,
    save_checkpoint,
    save_weights,
    set_rng_state,
)
from .config import TrainConfig, dump_config, selection_split
from .imitation import TeacherCache, imitation_loss

# What a run folder holds: a new run refuses to start over these unless told to (``force``).
RUN_FILES = ("last.pt", "last.yaml", "best.pt", "best.yaml", "best.weights.pt", "config.yaml", "val_history.json")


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


def rank_state_path(checkpoint: Path, rank: int, step: int) -> Path:
    """Where rank ``rank`` > 0 keeps its random states for the checkpoint saved at ``step`` (rank 0's are inside
    the checkpoint itself)."""
    return checkpoint.with_name(f"{checkpoint.stem}.rank{rank}.step{step}.rng")


def make_optimizer(params, config: TrainConfig) -> torch.optim.Optimizer:
    """AdamW, fused: one kernel for all parameters, 3 to 4 times faster a step than the per-tensor loop for the
    default planner on 2 cores (``benchmarks/bench_optimizer.py``)."""
    return torch.optim.AdamW(params, lr=config.optim.lr, weight_decay=config.optim.weight_decay, fused=True)


def available_cores() -> int:
    """The cores this process may run on (affinity), not the machine's count: more threads than that only wait."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def augmented_episodes(path: str | Path, graphs) -> list:
    """The episodes of an augmentation file (R2R's format), checked as a split is, and in no held-out house."""
    from ..data.r2r import check_references, episodes, parse_paths

    try:
        records = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise DataError(str(path), None, f"cannot read the augmentation ({err})") from None
    paths = parse_paths(records, str(path))
    check_references(paths, lambda scan: graphs[scan].index, str(path))
    held = next((p for p in paths if p.scan in HELDOUT_SCANS), None)
    if held is not None:
        raise DataError(str(path), f"path_id {held.path_id}", f"scan {held.scan} is a held-out house: no training "
                        "set holds one")
    return episodes(paths)


def selection_score(metrics: dict, split: str) -> float:
    """SR + SPL on ``split``'s validation subset (after the last epoch, when the whole split was run, the score
    of the subset's episodes within it), so that every epoch is compared on the same episodes."""
    key = f"{split}_subset" if f"{split}_subset_sr" in metrics else split
    return metrics.get(f"{key}_sr", 0.0) + metrics.get(f"{key}_spl", 0.0)


def lr_factor(config: TrainConfig, step: int, total_steps: int) -> float:
    """The learning rate at optimisation step ``step`` of a run of ``total_steps``, as a fraction of
    ``config.optim.lr``: a linear warm-up, then constant or a linear or cosine decay to ``lr_min`` at the last step."""
    warmup = max(1, config.optim.warmup_steps)
    if step < warmup or config.optim.lr_schedule == "constant":
        return min(1.0, (step + 1) / warmup)
    total = max(total_steps, warmup + 1)
    progress = min(1.0, (step - warmup) / (total - warmup))
    decay = 1 - progress if config.optim.lr_schedule == "linear" else 0.5 * (1 + math.cos(math.pi * progress))
    return config.optim.lr_min + (1 - config.optim.lr_min) * decay


def fast_bfloat16(device: torch.device) -> bool:
    """Whether ``device`` multiplies bfloat16 matrices in hardware (AMX or AVX512-BF16 on a CPU)."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return " amx_bf16" in flags or " avx512_bf16" in flags


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def make_views(config: TrainConfig, source: DataSource) -> ObjectObservations:
    from ..features.embeddings import make_embedder

    return ObjectObservations(source, make_embedder(config.embedding))


def resolve_device(name: str) -> torch.device:
    device = torch.device(name)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise DataError("config", f"device {name!r}", "CUDA is not available on this machine (use device=cpu)")
    return device


def prepare_run_folder(out: Path, resume: bool, force: bool) -> bool:
    """Check that ``out`` may hold this run; returns whether there is a run to resume. A folder with a run in it
    is continued (``resume``) or started over (``force``, which removes the run's files), never overwritten
    silently. Temp files left by a killed write are removed."""
    if resume and force:
        raise DataError(str(out), None, "--resume continues the run in this folder and --force starts it over: "
                        "pass one of them")
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temp_files(out)
    present = [name for name in RUN_FILES if (out / name).exists()]
    if force:
        for name in present:
            (out / name).unlink()
        for stale in out.glob("*.rng"):
            stale.unlink()
        shutil.rmtree(out / "tb", ignore_errors=True)
        return False
    if resume:
        if present and not (out / "last.pt").is_file():
            raise DataError(str(out), None, f"--resume: no last.pt to continue from (the folder holds "
                            f"{', '.join(present)}); use --force to start over")
        return (out / "last.pt").is_file()
    if present:
        raise DataError(str(out), None, f"this folder already holds a run ({', '.join(present)}): pass --resume "
                        "to continue it, or --force to start over and replace it")
    return False


class Trainer:
    def __init__(self, config: TrainConfig, out: str | Path, source: DataSource | None = None,
                 resume: bool = False, progress: bool = True, observations=None, init: str | Path | None = None,
                 force: bool = False):
        """``resume``: continue the run in ``out`` exactly; ``force``: replace the run in ``out``; ``init``: a
        checkpoint (e.g. pre-training's) whose matching weights start this run."""
        self.config, self.out, self.progress = config, Path(out), progress
        self.rank, self.world = distributed()
        self.device = resolve_device(config.runtime.device)
        resuming = (prepare_run_folder(self.out, resume, force) if self.rank == 0
                    else resume and (self.out / "last.pt").is_file())
        seed_everything(config.seed + self.rank)
        self.source = source or DataSource.resolve()
        self.graphs = GraphStore(self.source)
        self.observations = observations or make_views(config, self.source)
        torch.set_num_threads(config.runtime.threads or available_cores())
        self.model = StratXplorePlanner(config.model).to(self.device)
        if config.optim.trainable == "confidence":
            for name, p in self.model.named_parameters():
                p.requires_grad_(name.startswith("confidence."))
        trainable = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = make_optimizer(trainable, config)
        self.context = local_context(config.model, self.source, self.graphs, self.observations)
        views = (object_views(self.observations, self.source, self.graphs, config.view_objects)
                 if config.features is None
                 else store_views(config.features, config.model.feature_dim))
        self.policy = NeuralPolicy(self.model, views, self.graphs, context=self.context,
                                   coverage=config.features is None)
        self.episodes = load_task(config.dataset, config.train_split, self.source, self.graphs)
        if config.augment.paths is not None:
            self.episodes += augmented_episodes(config.augment.paths, self.graphs)
        # The learning-rate schedule is fixed by the run's length when it starts (and saved with it).
        self.state = {"epoch": 0, "batch": 0, "step": 0, "best": -1.0, "history": [],
                      "total_steps": self.total_steps()}
        self.scheduler = torch.optim.lr_scheduler.LambdaLR(self.optimizer, self.lr_factor)
        self.bf16 = fast_bfloat16(self.device) if config.runtime.bf16 is None else config.runtime.bf16
        self.teacher_cache = TeacherCache(config.runtime.teacher_cache_mb) if config.runtime.teacher_cache_mb else None
        self.text_cache, self.resumed_own_rng = None, {}
        if config.runtime.text_cache and self.model.text.frozen:
            from ..features.build import cache_root

            self.text_cache = cache_root() / "text" / f"{config.model.text}_frozen.npz"
            self.model.text.load_cache(self.text_cache)
        # The houses these weights never see: the selection split's, unless the weights it starts from saw them.
        self.state["held_out"] = sorted(HELDOUT_SCANS)
        if resuming:
            self._resume(self.out / "last.pt")
        else:
            if init is not None:
                start = load_checkpoint(init)
                load_matching_weights(self.model, start, str(init))
                self.state["held_out"] = sorted(HELDOUT_SCANS & held_out(start))
            if self.rank == 0:
                atomic_write(self.out / "config.yaml", lambda f: f.write(dump_config(config)))
        self._writer = None
        self._clock = time.time()

    def batches_per_epoch(self) -> int:
        n = min(len(self.episodes), self.config.train_episodes or len(self.episodes))
        return n // (self.config.optim.batch_size * self.world)

    def total_steps(self) -> int:
        return self.config.optim.epochs * self.batches_per_epoch()

    def lr_factor(self, step: int) -> float:
        return lr_factor(self.config, step, self.state["total_steps"])

    def _resume(self, path: Path) -> None:
        ckpt = load_checkpoint(path, self.config)
        load_weights(self.model, ckpt, str(path))
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        self.state = ckpt["progress"]
        if ckpt.get("world", 1) != self.world:
            raise DataError(str(path), None, f"saved by {ckpt.get('world', 1)} processes, resumed with "
                            f"{self.world}: the random states of each process cannot be restored")
        if self.rank == 0:
            mine = ckpt.get("rng")
            if mine is None:
                raise DataError(str(path), None, "no random states in the checkpoint: it cannot resume exactly")
        else:
            rng_path = rank_state_path(path, self.rank, self.state["step"])
            try:
                mine = torch.load(rng_path, weights_only=True)
            except FileNotFoundError:
                raise DataError(str(rng_path), None, f"missing: rank {self.rank}'s random states for step "
                                f"{self.state['step']} (the run was killed while saving?); resume cannot be "
                                "exact, use --force to start over") from None
            except Exception as err:
                raise DataError(str(rng_path), None, f"unreadable random states ({type(err).__name__}: {err}); "
                                "resume cannot be exact, use --force to start over") from None
        set_rng_state(mine["rng"])
        self.resumed_own_rng = mine.get("own", {})  # a subclass restores its generators from these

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

    def train(self, max_batches: int | None = None) -> dict:
        """Train to ``config.optim.epochs`` (or stop after ``max_batches`` more batches, for tests); returns the
        state."""
        cfg, done_now = self.config, 0
        while self.state["epoch"] < cfg.optim.epochs:
            epoch = self.state["epoch"]
            order = self.epoch_order(epoch)
            per_batch = cfg.optim.batch_size * self.world
            n_batches = len(order) // per_batch
            bar = tqdm(total=n_batches, initial=self.state["batch"], desc=f"epoch {epoch}", unit="batch",
                       disable=not self.progress or self.rank != 0)
            while self.state["batch"] < n_batches:
                if max_batches is not None and done_now >= max_batches:
                    bar.close()
                    return self.state
                b = self.state["batch"]
                shard = order[b * per_batch:(b + 1) * per_batch][self.rank::self.world]
                stats = self.train_step(shard)
                self.state["batch"] += 1
                self.state["step"] += 1
                done_now += 1
                bar.update(1)
                bar.set_postfix(loss=f"{stats['loss']:.3f}", acc=f"{stats['accuracy']:.2f}")
                if self.rank == 0 and self.state["step"] % cfg.runtime.log_every == 0:
                    for k, v in stats.items():
                        self.writer.add_scalar(f"train/{k}", v, self.state["step"])
                    self.writer.add_scalar("train/lr", self.scheduler.get_last_lr()[0], self.state["step"])
                if self.state["step"] % cfg.runtime.checkpoint_every == 0:
                    self.save("last.pt")
            bar.close()
            metrics = self.validate(final=epoch == cfg.optim.epochs - 1)
            self.state["epoch"] += 1
            self.state["batch"] = 0
            self.state["history"].append({"epoch": epoch, **metrics})
            # The best checkpoint is chosen on the selection split (SR + SPL): val_unseen is what it is reported on.
            score = selection_score(metrics, selection_split(cfg))
            improved = score > self.state["best"] or cfg.optim.trainable == "confidence"
            if improved:  # before last.pt is written: a resumed run must know the best so far
                self.state["best"] = score
            self.save("last.pt")
            if improved:
                self.save("best.pt")
                if self.rank == 0:  # weights only, small enough to share: what `stratxplore run` needs
                    save_weights(self.out / "best.weights.pt", self.config, self.model, metrics,
                                 frozenset(self.state.get("held_out", ())))
        return self.state

    def train_step(self, episodes) -> dict:
        self.model.train()
        if self.config.optim.trainable == "confidence":  # the frozen planner acts as it will when deployed
            self.model.eval()
            self.model.confidence.train()
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.bf16):
            loss, stats = imitation_loss(self.policy, episodes, self.graphs, self.config,
                                         self.config.seed * 1_000_003 + self.state["step"], self.world,
                                         self.teacher_cache)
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

    def validate(self, final: bool = False) -> dict:
        """Metrics of each validation split: a fixed random subset of ``val_episodes`` after an epoch, the whole
        splits after the last (``final``, unless ``val_full_at_end`` is off)."""
        if self.rank != 0:
            return {}
        metrics, cfg = {}, self.config
        for split in cfg.validation.splits:
            episodes = load_task(cfg.dataset, split, self.source, self.graphs)
            subset = fixed_sample(episodes, cfg.validation.episodes)
            run = episodes if final and cfg.validation.full_at_end else subset
            agent = PolicyAgent(NeuralPolicy(self.model, self.policy.views, self.graphs, context=self.context,
                                             coverage=self.policy.coverage))
            trajectories = run_agent(agent, run, self.graphs, max_steps=cfg.rollout.max_steps, progress=self.progress)
            summary = evaluate(trajectories, run, self.graphs).summary
            for k in ("sr", "spl", "ne", "tl", "ndtw", "cls"):
                metrics[f"{split}_{k}"] = summary[k]
                if self.writer:
                    self.writer.add_scalar(f"{split}/{k}", summary[k], self.state["step"])
            if run is not subset:  # the best epoch is chosen on the episodes every epoch was scored on
                ids = {ep.instr_id for ep in subset}
                on_subset = evaluate([t for t in trajectories if t["instr_id"] in ids], subset, self.graphs).summary
                metrics.update({f"{split}_subset_{k}": on_subset[k] for k in ("sr", "spl")})
        if metrics:
            write_json_atomic(self.out / "val_history.json",
                              self.state["history"] + [{"epoch": self.state["epoch"], **metrics}], indent=2)
        return metrics

    def own_rng(self) -> dict:
        """Random generators of a subclass, as plain data (saved with the process's random states; after a resume
        ``resumed_own_rng`` holds them)."""
        return {}

    def save(self, name: str) -> None:
        """Rank 0 writes the checkpoint with its own random states inside (one atomic file); other ranks write
        theirs beside it, named by the step (no collective, so a save on one rank only cannot hang)."""
        path = self.out / name
        # Wall-clock seconds of the run so far, across resumes (the time since the last save is redone after a kill).
        now = time.time()
        self.state["seconds"] = self.state.get("seconds", 0.0) + now - self._clock
        self._clock = now
        rng = {"rng": rng_state(), "own": self.own_rng()}
        if self.rank == 0 and self.text_cache is not None:
            self.model.text.save_cache(self.text_cache)
        if self.rank == 0:
            save_checkpoint(path, self.config, self.model, self.optimizer, self.scheduler, self.state,
                            {"saved_at": time.time(), "world": self.world, "rng": rng})
            return
        mine = rank_state_path(path, self.rank, self.state["step"])
        atomic_write(mine, lambda f: torch.save(rng, f), binary=True)
        # Keep this save's and the one before (rank 0 may not have replaced the checkpoint that needs it yet).
        saved = sorted(path.parent.glob(f"{path.stem}.rank{self.rank}.step*.rng"),
                       key=lambda p: int(p.suffixes[-2].removeprefix(".step")))
        for old in saved[:-2]:
            old.unlink(missing_ok=True)
