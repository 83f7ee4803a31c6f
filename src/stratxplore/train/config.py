"""Typed training configuration, saved as YAML beside every checkpoint."""

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import yaml

from ..data.errors import DataError
from ..data.fields import check_fields, check_ranges
from ..data.r2r import R2R_SPLITS, TRAINING_SPLITS
from ..model.config import ModelConfig

DEVICE = re.compile(r"cpu|cuda(:\d+)?")  # the devices a run may name (torch.device's spelling)

EMBEDDING_DIMS = {"minilm": 385, "glove": 51}  # view-feature size: object embedding + coverage


@dataclass(frozen=True)
class TrainConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    embedding: Literal["minilm", "glove"] = "minilm"
    batch_size: int = 32
    lr: float = 2e-4
    weight_decay: float = 0.01
    warmup_steps: int = 200
    # After the warm-up: "linear" or "cosine" decay to lr * lr_min over the whole run, or "constant".
    lr_schedule: Literal["linear", "cosine", "constant"] = "cosine"
    lr_min: float = 0.05
    epochs: int = 1
    max_steps: int = 15  # actions per episode
    loss_lambda: float = 0.4  # L = lambda * CE(action) + (1 - lambda) * confidence loss
    d_max: float = 3.0
    # "duet": a teacher-forced and a sampled rollout per batch; "teacher_forced": the first only; "on_policy": a
    # greedy rollout (the deployed planner's states) and a sampled one.
    recipe: Literal["duet", "teacher_forced", "on_policy"] = "teacher_forced"
    sample_weight: float = 1.0  # weight of the sampled rollout's agent-steps
    # Who labels every state (train/teacher.py): "shortest" sends the agent to the goal by the best route; "ndtw"
    # follows the reference path (DUET's R4R expert), the one R4R's CLS and nDTW score.
    teacher: Literal["shortest", "ndtw"] = "shortest"
    # Weight of the action loss at each episode's first decision, made with no history and where the planner is
    # least accurate (0.56 on val_unseen, 0.66 over all steps); measured at 3 and 10, no gain (first_step/table.md).
    first_step_weight: float = 1.0
    # Each branch's own scores supervised too, with this weight each (``imitation.ActionLoss``); 0 = the fused
    # scores only, as DUET. Measured at 0.5: each branch alone improves, their mix does not (branch_loss/table.md).
    branch_weight: float = 0.0
    # The mirror augmentation (train/mirror.py): each episode's teacher-forced rows seen reflected left to right,
    # "left" and "right" swapped in its instruction, with this probability per batch; 0 = off.
    mirror_prob: float = 0.0
    # First-view dropout (train/first_view_dropout.py): each episode's first teacher-forced decision seen without
    # its views (view and node features zeroed), with this probability per batch; 0 = off.
    first_view_dropout: float = 0.0
    # "progress" (BCE), "remaining" (1 - d_c / d_max to the reference not yet passed, BCE), the paper's
    # 1 - d_c / d_max (MSE), or the released code's softmax over -d_c (MSE).
    confidence_target: Literal["progress", "remaining", "paper", "softmax"] = "progress"
    # "all", or "confidence": the planner frozen, only the recovery-confidence head learns (its loss alone), so
    # the planner acts exactly as before; with a frozen planner every epoch validates the same, the last is kept.
    trainable: Literal["all", "confidence"] = "all"
    deviation_labels: Literal["paper", "swapped"] = "paper"  # DP's classes; the released code swaps 1 and 2
    batched_forward: bool = True  # one planner forward over all steps of a teacher-forced rollout
    forward_buckets: int = 4  # ... split into this many groups of rows of similar graph size (less padding)
    threads: int | None = None  # torch threads; None: the cores this process may use
    text_cache: bool = True  # keep a frozen text encoder's outputs on disk ($STRATXPLORE_CACHE/text/)
    seed: int = 0
    dataset: Literal["r2r", "r4r"] = "r2r"  # the task of training and validation (R4R: generated from R2R)
    train_split: str = "train"  # train less the selection split's houses (data/heldout.py)
    train_episodes: int | None = None  # a prefix of the shuffled split (tests, quick runs)
    # R2R-format paths trained on beside train's (``stratxplore data augment``: the speaker-free augmentation)
    augment: str | None = None
    val_splits: tuple[str, ...] = ("heldout", "val_seen", "val_unseen")
    val_episodes: int | None = None  # a fixed random subset of each split validated after an epoch (None: all)
    val_full_at_end: bool = True  # ... and the whole splits after the last epoch
    # The split whose SR + SPL picks best.pt; None: the first of val_splits, by default the selection split, whose
    # houses no training set holds (val_seen's are train's, val_unseen is the reported split).
    select_on: str | None = None
    checkpoint_every: int = 200  # batches
    log_every: int = 20
    # Train under bfloat16 autocast (the attention itself stays in float32). None: where the device has fast
    # bfloat16 products (a CPU with AMX or AVX512-BF16, a GPU that supports it), where it trains 1.3x faster.
    bf16: bool | None = None
    teacher_cache_mb: int = 4096  # keep the teacher-forced rows of each path (0: rebuild them every batch)
    device: str = "cpu"  # "cuda" or "cuda:1": the model and every batch tensor go there
    features: str | None = None  # an HDF5 store of (36, D) view features in the DUET layout, instead of objects
    # The objects in the view features: those listed at each viewpoint (within about 3 m of it), or those and the
    # objects in sight beyond them ("sighted", features/sightlines.py).
    view_objects: Literal["annotated", "sighted"] = "annotated"
    # Pre-training task mix: relative weights of MLM, SAP, MRC, DP, and OG (REVERIE object grounding).
    pretrain_tasks: dict[str, float] = field(default_factory=lambda: {"mlm": 1.0, "sap": 1.0, "mrc": 1.0, "dp": 1.0})
    pretrain_steps: int = 1000

    def __post_init__(self):
        check_fields(self)
        check_ranges(self, at_least_1=("batch_size", "epochs", "max_steps", "forward_buckets", "threads",
                                       "train_episodes", "val_episodes", "checkpoint_every", "log_every",
                                       "pretrain_steps"),
                     at_least_0=("weight_decay", "warmup_steps", "sample_weight", "first_step_weight",
                                 "branch_weight", "teacher_cache_mb"),
                     fractions=("lr_min", "loss_lambda", "mirror_prob", "first_view_dropout"),
                     positive=("lr", "d_max"))
        if self.train_split not in TRAINING_SPLITS:
            raise ValueError(f"train_split must be one of {', '.join(TRAINING_SPLITS)} (heldout is the selection "
                             f"split, never trained on; the val splits are reported), got {self.train_split!r}")
        if not set(self.val_splits) <= set(R2R_SPLITS[:-1]):
            raise ValueError(f"val_splits must be among {', '.join(R2R_SPLITS[:-1])} (the test split has no goals), "
                             f"got {list(self.val_splits)}")
        if self.val_splits and self.select_on is not None and self.select_on not in self.val_splits:  # scores 0
            raise ValueError(f"select_on must be one of the val_splits {list(self.val_splits)}, got "
                             f"{self.select_on!r}")
        self._check_combinations()
        if self.embedding not in EMBEDDING_DIMS:
            raise ValueError(f"unknown embedding {self.embedding!r} (known: {', '.join(EMBEDDING_DIMS)})")
        dim = EMBEDDING_DIMS[self.embedding]
        if self.features is None and self.model.feature_dim != dim:
            raise ValueError(f"embedding {self.embedding!r} gives {dim}-d view features, but model.feature_dim is "
                             f"{self.model.feature_dim}")

    def _check_combinations(self) -> None:
        """Options that are each valid but not together."""
        if self.augment is not None and self.dataset != "r2r":
            raise ValueError(f"augment adds R2R paths; the run's dataset is {self.dataset!r}")
        if not DEVICE.fullmatch(self.device):
            raise ValueError(f"device must be cpu, cuda or cuda:N, got {self.device!r}")
        if any(w < 0 for w in self.pretrain_tasks.values()) or not any(self.pretrain_tasks.values()):
            raise ValueError(f"pretrain_tasks must be weights >= 0, not all 0, got {self.pretrain_tasks!r}")
        if self.first_view_dropout and not self.batched_forward:
            raise ValueError("first_view_dropout hides views in the batched teacher-forced rows only")
        if self.mirror_prob and (self.model.local_branch != "panorama" or not self.batched_forward):
            raise ValueError("mirror_prob reflects the batched teacher-forced rows of the panorama branch only "
                             f"(local_branch {self.model.local_branch!r}, batched_forward {self.batched_forward})")


def selection_split(config: TrainConfig) -> str | None:
    """The split whose SR + SPL picks a run's best checkpoint."""
    return config.select_on or (config.val_splits[0] if config.val_splits else None)


def to_dict(config) -> dict:
    return dataclasses.asdict(config)


# Fields of earlier releases that no longer exist; a checkpoint that has them still loads.
REMOVED = {"teacher_prob"}


def from_dict(raw: dict, where: str = "config", saved: bool = False) -> TrainConfig:
    """``saved``: read from a checkpoint, where absent model fields take their legacy values."""
    try:
        fields = raw.get("model", {})
        model = ModelConfig.saved(fields) if saved else ModelConfig.read(fields)
        rest = {k: v for k, v in raw.items() if k != "model" and not (saved and k in REMOVED)}
        if isinstance(rest.get("val_splits"), list):  # YAML's list (a string stays one, and is refused)
            rest["val_splits"] = tuple(rest["val_splits"])
        return TrainConfig(model=model, **rest)
    except (TypeError, ValueError) as err:
        raise DataError(where, None, f"not a training configuration ({err})") from None


def with_overrides(config: TrainConfig, assignments: list[str], where: str = "--set") -> TrainConfig:
    """``config`` with ``KEY=VALUE`` assignments applied (``model.hidden=128``; values read as YAML)."""
    raw = to_dict(config)
    for item in assignments:
        key, sep, value = item.partition("=")
        if not sep:
            raise DataError(where, item, "expected KEY=VALUE")
        names, target = key.split("."), raw
        for i, name in enumerate(names):
            at = ".".join(names[:i])
            if not isinstance(target, dict):
                raise DataError(where, item, f"{at!r} is a value, not a group of fields")
            if name not in target:
                raise DataError(where, item, f"unknown config field {key!r}; the fields"
                                + (f" of {at!r}" if at else "") + f" are: {', '.join(sorted(target))}")
            if i < len(names) - 1:
                target = target[name]
        target[names[-1]] = yaml.safe_load(value)
    return from_dict(raw, where)


def load_config(path: str | Path) -> TrainConfig:
    path = Path(path)
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise DataError(str(path), None, f"cannot read the configuration ({err})") from None
    return from_dict(raw, str(path))


def dump_config(config: TrainConfig) -> str:
    return yaml.safe_dump(to_dict(config), sort_keys=False)


# Fields that may change when a run resumes: they change neither what the weights mean nor the schedule (the
# learning-rate schedule is fixed by ``epochs`` when the run starts, so it is not here).
RESUMABLE = {"checkpoint_every", "log_every", "val_episodes", "val_full_at_end", "val_splits", "device", "threads",
             "text_cache", "forward_buckets", "teacher_cache_mb"}


def config_differences(saved: TrainConfig, current: TrainConfig) -> list[str]:
    a, b = _flat(to_dict(saved)), _flat(to_dict(current))
    return [f"{k}: checkpoint has {a.get(k)!r}, asked for {b.get(k)!r}" for k in sorted(set(a) | set(b))
            if a.get(k) != b.get(k) and k.split(".")[0] not in RESUMABLE]


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and k != "pretrain_tasks":
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = list(v) if isinstance(v, tuple) else v
    return out
