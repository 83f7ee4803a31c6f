"""Checkpoints written atomically (temp file, then rename) with everything needed to resume exactly: weights,
optimizer, scheduler, the position in the epoch, and the configuration (also as YAML beside it); the trainer keeps
each process's random states in a small file beside it."""

import random
from pathlib import Path

import numpy as np
import torch

from ..data.errors import DataError
from ..data.io import atomic_write
from .config import TrainConfig, config_differences, dump_config, from_dict, to_dict


def rng_state() -> dict:
    return {"python": random.getstate(), "numpy": np.random.get_state(), "torch": torch.get_rng_state()}


def set_rng_state(state: dict) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])


def save_checkpoint(path: str | Path, config: TrainConfig, model, optimizer, scheduler, progress: dict,
                    extra: dict | None = None) -> Path:
    path = Path(path)
    state = {"config": to_dict(config), "model": _trainable_state(model), "optimizer": optimizer.state_dict(),
             "scheduler": scheduler.state_dict(), "progress": progress, **(extra or {})}
    atomic_write(path, lambda f: torch.save(state, f), binary=True)
    atomic_write(path.with_suffix(".yaml"), lambda f: f.write(dump_config(config)))
    return path


def save_weights(path: str | Path, config: TrainConfig, model, metrics: dict | None = None) -> Path:
    """The trainable weights and the configuration only (no optimizer): for running and sharing."""
    state = {"config": to_dict(config), "model": _trainable_state(model), "metrics": metrics or {}}
    atomic_write(Path(path), lambda f: torch.save(state, f), binary=True)
    return Path(path)


def load_checkpoint(path: str | Path, config: TrainConfig | None = None) -> dict:
    """The checkpoint's contents; with ``config``, a mismatch that changes the model or the run is an error."""
    path = Path(path)
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except FileNotFoundError:
        raise DataError(str(path), None, "checkpoint not found") from None
    except Exception as err:  # a truncated or foreign file
        raise DataError(str(path), None, f"not a readable checkpoint ({err})") from None
    if not isinstance(state, dict) or "config" not in state or "model" not in state:
        raise DataError(str(path), None, "not a stratxplore checkpoint")
    state["config"] = from_dict(state["config"], str(path))
    if config is not None:
        diff = config_differences(state["config"], config)
        if diff:
            raise DataError(str(path), None, "the checkpoint was trained with another configuration: "
                            + "; ".join(diff))
    return state


def _trainable_state(model) -> dict:
    """The weights, without a frozen text encoder's (they come from the MiniLM package, not the checkpoint)."""
    model = getattr(model, "module", model)
    frozen = model.config.text == "minilm" and model.config.freeze_text
    return {k: v for k, v in model.state_dict().items() if not (frozen and k.startswith("text.bert."))}


def load_weights(model, state: dict) -> None:
    model = getattr(model, "module", model)
    missing, unexpected = model.load_state_dict(state["model"], strict=False)
    frozen = model.config.text == "minilm" and model.config.freeze_text
    missing = [k for k in missing if not (frozen and k.startswith("text.bert."))]
    if missing or unexpected:
        raise DataError("checkpoint", None, f"weights do not fit the model (missing {missing[:3]}, "
                        f"unexpected {unexpected[:3]})")


def load_matching_weights(model, state: dict) -> list[str]:
    """Start from another run's weights where names and shapes agree (pre-training heads may differ); returns
    the names loaded."""
    model = getattr(model, "module", model)
    own = model.state_dict()
    taken = {k: v for k, v in state["model"].items() if k in own and own[k].shape == v.shape}
    model.load_state_dict(taken, strict=False)
    return sorted(taken)
