"""Checkpoints written atomically (temp file, then rename) with everything needed to resume exactly: weights,
optimizer, scheduler, the position in the epoch, the configuration (also as YAML beside it) and rank 0's random
states, all in one file, so a kill at any moment leaves either the previous checkpoint or the new one. Everything is
tensors and plain data, read back with ``weights_only=True`` (``model.weights``): opening a checkpoint runs no code.
"""

import random
from pathlib import Path

import numpy as np
import torch

from ..data.errors import DataError
from ..data.io import atomic_write
from ..model.layers import CrossModalLayer
from ..model.weights import held_out, load_weights, read_state, trainable_state
from .config import TrainConfig, config_differences, dump_config, from_dict, to_dict

__all__ = ["average_weights", "load_checkpoint", "load_matching_weights", "load_weights", "rng_state",
           "save_checkpoint", "save_weights", "set_rng_state"]

# The fields of a run that a planner reads at inference (``NeuralPolicy.from_checkpoint``): weights averaged over
# files must agree on them, or the mean would be read with inputs one of them never saw.
INFERENCE_FIELDS = ("model", "embedding", "features", "view_objects")


def python_rng(state: tuple) -> dict:
    """``random.getstate()`` as plain data."""
    version, internal, gauss = state
    return {"version": version, "internal": list(internal), "gauss": gauss}


def restore_python_rng(state: dict) -> tuple:
    return state["version"], tuple(int(x) for x in state["internal"]), state["gauss"]


def rng_state() -> dict:
    """This process's random states (python, numpy, torch) as tensors and plain data."""
    kind, keys, pos, has_gauss, gauss = np.random.get_state()
    return {"python": python_rng(random.getstate()),
            "numpy": {"kind": kind, "keys": torch.from_numpy(keys.astype(np.int64)), "pos": int(pos),
                      "has_gauss": int(has_gauss), "gauss": float(gauss)},
            "torch": torch.get_rng_state()}


def set_rng_state(state: dict) -> None:
    random.setstate(restore_python_rng(state["python"]))
    n = state["numpy"]
    np.random.set_state((n["kind"], n["keys"].numpy().astype(np.uint32), n["pos"], n["has_gauss"], n["gauss"]))
    torch.set_rng_state(state["torch"])


def plain(value):
    """numpy scalars and tuples as the plain Python values a weights-only load accepts."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(plain(v) for v in value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def save_checkpoint(path: str | Path, config: TrainConfig, model, optimizer, scheduler, progress: dict,
                    extra: dict | None = None) -> Path:
    path = Path(path)
    state = {"config": to_dict(config), "model": trainable_state(model), "optimizer": optimizer.state_dict(),
             "scheduler": scheduler.state_dict(), "progress": plain(progress), **plain(extra or {})}
    atomic_write(path, lambda f: torch.save(state, f), binary=True)
    atomic_write(path.with_suffix(".yaml"), lambda f: f.write(dump_config(config)))
    return path


def save_weights(path: str | Path, config: TrainConfig, model, metrics: dict | None = None,
                 held_out: frozenset[str] = frozenset()) -> Path:
    """The trainable weights and the configuration only (no optimizer): for running and sharing; ``held_out``: the
    houses they never trained on (``model.weights.held_out``)."""
    state = {"config": to_dict(config), "model": trainable_state(model), "metrics": plain(metrics or {}),
             "held_out": sorted(held_out)}
    atomic_write(Path(path), lambda f: torch.save(state, f), binary=True)
    return Path(path)


def average_weights(paths: list[str | Path], out: str | Path) -> Path:
    """The element-wise mean of the weights of several files of one planner, written to ``out`` as a weights file
    with the first file's configuration: stochastic weight averaging over a run's epochs (Izmailov et al., 2018) or
    a uniform "model soup" of fine-tunes from one start (Wortsman et al., 2022). The mean of weights is only a
    model when they share a start, so use it on a run's own epochs or fine-tunes of one checkpoint.
    Tensors that are not floating point (counters, index buffers) must be equal in every file."""
    if len(paths) < 2:
        raise ValueError("average_weights needs at least two files")
    states = [read_state(p) for p in paths]
    first, keys = states[0], set(states[0]["model"])
    for path, state in zip(paths[1:], states[1:]):
        for field in INFERENCE_FIELDS:
            if state["config"].get(field) != first["config"].get(field):
                raise DataError(str(path), None, f"its {field!r} differs from {paths[0]}'s, so their weights do not "
                                "mean the same thing")
        if set(state["model"]) != keys:
            raise DataError(str(path), None, f"holds other weights than {paths[0]} "
                            f"(e.g. {sorted(set(state['model']) ^ keys)[:3]})")
        for name in keys:
            a, b = first["model"][name], state["model"][name]
            if a.shape != b.shape or (not a.is_floating_point() and not torch.equal(a, b)):
                raise DataError(str(path), name, f"does not match {paths[0]} (shape {tuple(b.shape)} against "
                                f"{tuple(a.shape)}, or an integer tensor that differs)")
    model = {name: (torch.stack([s["model"][name].double() for s in states]).mean(0).to(tensor.dtype)
                    if tensor.is_floating_point() else tensor)
             for name, tensor in first["model"].items()}
    state = {"config": first["config"], "model": model, "metrics": {"averaged": [str(p) for p in paths]},
             "held_out": sorted(frozenset.intersection(*map(held_out, states)))}
    atomic_write(Path(out), lambda f: torch.save(state, f), binary=True)
    return Path(out)


def load_checkpoint(path: str | Path, config: TrainConfig | None = None) -> dict:
    """The checkpoint's contents, ``config`` parsed; with ``config``, a mismatch that changes the model or the run
    is an error that lists the differences."""
    state = read_state(path)
    state["config"] = from_dict(state["config"], str(path), saved=True)
    if config is not None:
        diff = config_differences(state["config"], config)
        if diff:
            raise DataError(str(path), None, "the checkpoint was trained with another configuration: "
                            + "; ".join(diff))
    return state


def load_matching_weights(model, state: dict, where: str = "--init") -> list[str]:
    """Start from another run's weights where names agree (pre-training heads may differ, a deeper branch has
    layers the weights lack); returns the names loaded. A weight of the same name and another shape means another
    architecture (another hidden size, say), and is an error naming it, as are weights of which none fit. A
    transformer layer the weights lack, in a stack where they hold other layers (a deeper branch grown from a
    shallower one), starts near the identity (``CrossModalLayer.start_near_identity``), not at random: the grown
    model starts close to the trained one."""
    model = getattr(model, "module", model)
    own = model.state_dict()
    other = [k for k, v in state["model"].items() if k in own and own[k].shape != v.shape]
    if other:
        k = other[0]
        raise DataError(where, None, f"another architecture: {len(other)} weights have other shapes than this "
                        f"model's (e.g. {k}: {tuple(state['model'][k].shape)} against {tuple(own[k].shape)}); "
                        "start from a checkpoint of the same model settings")
    taken = {k: v for k, v in state["model"].items() if k in own}
    if not taken:
        raise DataError(where, None, "none of its weights has a name of this model's: not a planner checkpoint")
    model.load_state_dict(taken, strict=False)
    for stack_name, stack in model.named_modules():
        if not isinstance(stack, torch.nn.ModuleList):
            continue
        loaded = [any(k.startswith(f"{stack_name}.{i}.") for k in taken) for i in range(len(stack))]
        for layer, was_loaded in zip(stack, loaded):
            if any(loaded) and not was_loaded and isinstance(layer, CrossModalLayer):
                layer.start_near_identity()
    return sorted(taken)
