"""Typed training configuration, saved as YAML beside every checkpoint.

The fields come in groups, each its own dataclass: what is trained (``model``), on what (the top level), how it is
optimised (``optim``), how episodes are rolled out and labelled (``rollout``), what it is scored by (``loss``), how
the data is augmented (``augment``), how it is validated (``validation``), how it is run fast (``runtime``), and
pre-training (``pretrain``). A file or ``--set`` written for the earlier flat layout (``lr: 1e-4``,
``val_splits: [...]``) is read through ``FLAT``.
"""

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
class OptimConfig:
    batch_size: int = 32
    lr: float = 2e-4
    weight_decay: float = 0.01
    warmup_steps: int = 200
    # After the warm-up: "linear" or "cosine" decay to lr * lr_min over the whole run, or "constant".
    lr_schedule: Literal["linear", "cosine", "constant"] = "cosine"
    lr_min: float = 0.05
    epochs: int = 1
    # "all", or "confidence": the planner frozen, only the recovery-confidence head learns (its loss alone), so
    # the planner acts exactly as before; with a frozen planner every epoch validates the same, the last is kept.
    trainable: Literal["all", "confidence"] = "all"

    def __post_init__(self):
        check_fields(self, "optim.")
        check_ranges(self, "optim.", at_least_1=("batch_size", "epochs"), at_least_0=("weight_decay", "warmup_steps"),
                     fractions=("lr_min",), positive=("lr",))


@dataclass(frozen=True)
class RolloutConfig:
    # "duet": a teacher-forced and a sampled rollout per batch; "teacher_forced": the first only; "on_policy": a
    # greedy rollout (the deployed planner's states) and a sampled one.
    recipe: Literal["duet", "teacher_forced", "on_policy"] = "teacher_forced"
    max_steps: int = 15  # actions per episode
    sample_weight: float = 1.0  # weight of the sampled rollout's agent-steps
    # Who labels every state (train/teacher.py): "shortest" sends the agent to the goal by the best route; "ndtw"
    # follows the reference path (DUET's R4R expert), the one R4R's CLS and nDTW score.
    teacher: Literal["shortest", "ndtw"] = "shortest"

    def __post_init__(self):
        check_fields(self, "rollout.")
        check_ranges(self, "rollout.", at_least_1=("max_steps",), at_least_0=("sample_weight",))


@dataclass(frozen=True)
class LossConfig:
    action_weight: float = 0.4  # the paper's lambda: L = lambda * CE(action) + (1 - lambda) * confidence loss
    d_max: float = 3.0  # metres off the reference at which the confidence target reaches 0
    # Weight of the action loss at each episode's first decision, made with no history and where the planner is
    # least accurate (0.56 on val_unseen, 0.66 over all steps); measured at 3 and 10, no gain (first_step/table.md).
    first_step_weight: float = 1.0
    # Each branch's own scores supervised too, with this weight each (``imitation.ActionLoss``); 0 = the fused
    # scores only, as DUET. Measured at 0.5: each branch alone improves, their mix does not (branch_loss/table.md).
    branch_weight: float = 0.0
    # "progress" (BCE), "remaining" (1 - d_c / d_max to the reference not yet passed, BCE), the paper's
    # 1 - d_c / d_max (MSE), or the released code's softmax over -d_c (MSE).
    confidence_target: Literal["progress", "remaining", "paper", "softmax"] = "progress"
    deviation_labels: Literal["paper", "swapped"] = "paper"  # DP's classes; the released code swaps 1 and 2

    def __post_init__(self):
        check_fields(self, "loss.")
        check_ranges(self, "loss.", at_least_0=("first_step_weight", "branch_weight"), fractions=("action_weight",),
                     positive=("d_max",))


@dataclass(frozen=True)
class AugmentConfig:
    # The mirror augmentation (train/mirror.py): each episode's teacher-forced rows seen reflected left to right,
    # "left" and "right" swapped in its instruction, with this probability per batch; 0 = off.
    mirror_prob: float = 0.0
    # First-view dropout (train/first_view_dropout.py): each episode's first teacher-forced decision seen without
    # its views (view and node features zeroed), with this probability per batch; 0 = off.
    first_view_dropout: float = 0.0
    # R2R-format paths trained on beside train's (``stratxplore data augment``: the speaker-free augmentation)
    paths: str | None = None

    def __post_init__(self):
        check_fields(self, "augment.")
        check_ranges(self, "augment.", fractions=("mirror_prob", "first_view_dropout"))


@dataclass(frozen=True)
class ValidationConfig:
    splits: tuple[str, ...] = ("heldout", "val_seen", "val_unseen")
    episodes: int | None = None  # a fixed random subset of each split validated after an epoch (None: all)
    full_at_end: bool = True  # ... and the whole splits after the last epoch
    # The split whose SR + SPL picks best.pt; None: the first of the splits, by default the selection split, whose
    # houses no training set holds (val_seen's are train's, val_unseen is the reported split).
    select_on: str | None = None

    def __post_init__(self):
        check_fields(self, "validation.")
        check_ranges(self, "validation.", at_least_1=("episodes",))
        if not set(self.splits) <= set(R2R_SPLITS[:-1]):
            raise ValueError(f"validation.splits must be among {', '.join(R2R_SPLITS[:-1])} (the test split has no "
                             f"goals), got {list(self.splits)}")
        if self.splits and self.select_on is not None and self.select_on not in self.splits:  # it would score 0
            raise ValueError(f"validation.select_on must be one of the splits {list(self.splits)}, got "
                             f"{self.select_on!r}")


@dataclass(frozen=True)
class RuntimeConfig:
    """How a run is made fast and where it writes; nothing here changes what is learned (``bf16`` and the
    batched forward change it by rounding only)."""
    batched_forward: bool = True  # one planner forward over all steps of a teacher-forced rollout
    forward_buckets: int = 4  # ... split into this many groups of rows of similar graph size (less padding)
    threads: int | None = None  # torch threads; None: the cores this process may use
    text_cache: bool = True  # keep a frozen text encoder's outputs on disk ($STRATXPLORE_CACHE/text/)
    # Train under bfloat16 autocast (the attention itself stays in float32). None: where the device has fast
    # bfloat16 products (a CPU with AMX or AVX512-BF16, a GPU that supports it), where it trains 1.3x faster.
    bf16: bool | None = None
    teacher_cache_mb: int = 4096  # keep the teacher-forced rows of each path (0: rebuild them every batch)
    device: str = "cpu"  # "cuda" or "cuda:1": the model and every batch tensor go there
    checkpoint_every: int = 200  # batches
    log_every: int = 20

    def __post_init__(self):
        check_fields(self, "runtime.")
        check_ranges(self, "runtime.", at_least_1=("forward_buckets", "threads", "checkpoint_every", "log_every"),
                     at_least_0=("teacher_cache_mb",))
        if not DEVICE.fullmatch(self.device):
            raise ValueError(f"runtime.device must be cpu, cuda or cuda:N, got {self.device!r}")


@dataclass(frozen=True)
class PretrainConfig:
    # The task mix: relative weights of MLM, SAP, MRC, DP, and OG (REVERIE object grounding).
    tasks: dict[str, float] = field(default_factory=lambda: {"mlm": 1.0, "sap": 1.0, "mrc": 1.0, "dp": 1.0})
    steps: int = 1000

    def __post_init__(self):
        check_fields(self, "pretrain.")
        check_ranges(self, "pretrain.", at_least_1=("steps",))
        if any(w < 0 for w in self.tasks.values()) or not any(self.tasks.values()):
            raise ValueError(f"pretrain.tasks must be weights >= 0, not all 0, got {self.tasks!r}")


GROUPS = {"optim": OptimConfig, "rollout": RolloutConfig, "loss": LossConfig, "augment": AugmentConfig,
          "validation": ValidationConfig, "runtime": RuntimeConfig, "pretrain": PretrainConfig}


@dataclass(frozen=True)
class TrainConfig:
    model: ModelConfig = field(default_factory=ModelConfig)
    embedding: Literal["minilm", "glove"] = "minilm"
    features: str | None = None  # an HDF5 store of (36, D) view features in the DUET layout, instead of objects
    # The objects in the view features: those listed at each viewpoint (within about 3 m of it), or those and the
    # objects in sight beyond them ("sighted", features/sightlines.py).
    view_objects: Literal["annotated", "sighted"] = "annotated"
    dataset: Literal["r2r", "r4r"] = "r2r"  # the task of training and validation (R4R: generated from R2R)
    train_split: str = "train"  # train less the selection split's houses (data/heldout.py)
    train_episodes: int | None = None  # a prefix of the shuffled split (tests, quick runs)
    seed: int = 0
    optim: OptimConfig = field(default_factory=OptimConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    runtime: RuntimeConfig = field(default_factory=RuntimeConfig)
    pretrain: PretrainConfig = field(default_factory=PretrainConfig)

    def __post_init__(self):
        check_fields(self)
        check_ranges(self, at_least_1=("train_episodes",))
        if self.train_split not in TRAINING_SPLITS:
            raise ValueError(f"train_split must be one of {', '.join(TRAINING_SPLITS)} (heldout is the selection "
                             f"split, never trained on; the val splits are reported), got {self.train_split!r}")
        self._check_combinations()
        if self.embedding not in EMBEDDING_DIMS:
            raise ValueError(f"unknown embedding {self.embedding!r} (known: {', '.join(EMBEDDING_DIMS)})")
        dim = EMBEDDING_DIMS[self.embedding]
        if self.features is None and self.model.feature_dim != dim:
            raise ValueError(f"embedding {self.embedding!r} gives {dim}-d view features, but model.feature_dim is "
                             f"{self.model.feature_dim}")

    def _check_combinations(self) -> None:
        """Options that are each valid but not together."""
        if self.augment.paths is not None and self.dataset != "r2r":
            raise ValueError(f"augment.paths adds R2R paths; the run's dataset is {self.dataset!r}")
        batched = self.runtime.batched_forward
        if self.augment.first_view_dropout and not batched:
            raise ValueError("augment.first_view_dropout hides views in the batched teacher-forced rows only")
        if self.augment.mirror_prob and (self.model.local_branch != "panorama" or not batched):
            raise ValueError("augment.mirror_prob reflects the batched teacher-forced rows of the panorama branch "
                             f"only (local_branch {self.model.local_branch!r}, batched_forward {batched})")


def selection_split(config: TrainConfig) -> str | None:
    """The split whose SR + SPL picks a run's best checkpoint."""
    v = config.validation
    return v.select_on or (v.splits[0] if v.splits else None)


def to_dict(config) -> dict:
    return dataclasses.asdict(config)


# The flat layout's names (files and ``--set`` written before the groups), and where each lives now.
FLAT = {**{k: f"optim.{k}" for k in ("batch_size", "lr", "weight_decay", "warmup_steps", "lr_schedule", "lr_min",
                                     "epochs", "trainable")},
        **{k: f"rollout.{k}" for k in ("recipe", "max_steps", "sample_weight", "teacher")},
        "loss_lambda": "loss.action_weight",
        **{k: f"loss.{k}" for k in ("d_max", "first_step_weight", "branch_weight", "confidence_target",
                                    "deviation_labels")},
        "mirror_prob": "augment.mirror_prob", "first_view_dropout": "augment.first_view_dropout",
        "augment": "augment.paths",
        "val_splits": "validation.splits", "val_episodes": "validation.episodes",
        "val_full_at_end": "validation.full_at_end", "select_on": "validation.select_on",
        **{k: f"runtime.{k}" for k in ("batched_forward", "forward_buckets", "threads", "text_cache",
                                       "checkpoint_every", "log_every", "bf16", "teacher_cache_mb", "device")},
        "pretrain_tasks": "pretrain.tasks", "pretrain_steps": "pretrain.steps"}

# Fields of earlier releases that no longer exist; a checkpoint that has them still loads.
REMOVED = {"teacher_prob"}


def _grouped(raw: dict) -> dict:
    """``raw`` with every flat-layout field moved into its group (both layouts of one field at once is an error)."""
    def flat(key, value) -> bool:  # ``augment`` is both a flat name (the paths) and a group
        return key in FLAT and not (key in GROUPS and isinstance(value, dict))

    out = {k: dict(v) if isinstance(v, dict) else v for k, v in raw.items() if not flat(k, v)}
    for old, value in raw.items():
        if not flat(old, value):
            continue
        group, name = FLAT[old].split(".")
        target = out.setdefault(group, {})
        if not isinstance(target, dict) or name in target:
            raise ValueError(f"{old} is the flat layout's name of {FLAT[old]}: give one of them")
        target[name] = value
    return out


def replaced(config: TrainConfig, **changes) -> TrainConfig:
    """``config`` with fields changed, each named as ``group__field`` or by its flat-layout name
    (``replaced(c, optim__lr=1e-4)`` or ``replaced(c, lr=1e-4)``); every changed group is checked again."""
    groups: dict[str, dict] = {}
    top = {}
    for key, value in changes.items():
        whole = key in GROUPS and isinstance(value, GROUPS[key])  # ``augment=AugmentConfig(...)``: the group
        group, _, name = (key, "", "") if whole else FLAT.get(key, key.replace("__", ".")).partition(".")
        if name:
            groups.setdefault(group, {})[name] = value
        else:
            top[key] = value
    return dataclasses.replace(config, **{g: dataclasses.replace(getattr(config, g), **f) for g, f in groups.items()},
                               **top)


def from_dict(raw: dict, where: str = "config", saved: bool = False) -> TrainConfig:
    """``saved``: read from a checkpoint, where absent model fields take their legacy values."""
    try:
        raw = _grouped({k: v for k, v in raw.items() if not (saved and k in REMOVED)})
        fields = raw.get("model", {})
        model = ModelConfig.saved(fields) if saved else ModelConfig.read(fields)
        groups = {}
        for name, cls in GROUPS.items():
            given = raw.get(name, {})
            if not isinstance(given, dict):
                raise TypeError(f"{name} is a group of fields ({', '.join(f.name for f in dataclasses.fields(cls))})")
            groups[name] = cls(**{k: tuple(v) if isinstance(v, list) and k == "splits" else v
                                  for k, v in given.items()})
        rest = {k: v for k, v in raw.items() if k != "model" and k not in GROUPS}
        return TrainConfig(model=model, **groups, **rest)
    except (TypeError, ValueError) as err:
        raise DataError(where, None, f"not a training configuration ({err})") from None


def with_overrides(config: TrainConfig, assignments: list[str], where: str = "--set") -> TrainConfig:
    """``config`` with ``KEY=VALUE`` assignments applied (``optim.lr=1e-4``, ``model.hidden=128``; values read as
    YAML; a flat-layout key such as ``lr`` names its grouped field)."""
    raw = to_dict(config)
    for item in assignments:
        key, sep, value = item.partition("=")
        if not sep:
            raise DataError(where, item, "expected KEY=VALUE")
        key = FLAT.get(key, key)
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
    if not isinstance(raw, dict):
        raise DataError(str(path), None, "not a training configuration (a mapping of fields)")
    return from_dict(raw, str(path))


def dump_config(config: TrainConfig) -> str:
    return yaml.safe_dump(to_dict(config), sort_keys=False)


# Fields that may change when a run resumes: they change neither what the weights mean nor the schedule (the
# learning-rate schedule is fixed by ``optim.epochs`` when the run starts, so it is not here).
RESUMABLE = {"runtime.checkpoint_every", "runtime.log_every", "runtime.device", "runtime.threads",
             "runtime.text_cache", "runtime.forward_buckets", "runtime.teacher_cache_mb", "validation.episodes",
             "validation.full_at_end", "validation.splits"}


def config_differences(saved: TrainConfig, current: TrainConfig) -> list[str]:
    a, b = _flat(to_dict(saved)), _flat(to_dict(current))
    return [f"{k}: checkpoint has {a.get(k)!r}, asked for {b.get(k)!r}" for k in sorted(set(a) | set(b))
            if a.get(k) != b.get(k) and k not in RESUMABLE]


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and f"{prefix}{k}" != "pretrain.tasks":
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = list(v) if isinstance(v, tuple) else v
    return out
