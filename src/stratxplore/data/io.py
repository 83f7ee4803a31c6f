"""Atomic writes: a temp file in the target's folder, then a rename, so a crash never leaves half a file."""

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO

from .errors import DataError

TEMP_SUFFIX = ".tmp"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[IO], None], binary: bool = False) -> Path:
    """Write ``path`` through ``write(file)`` into a temp file beside it, then rename: readers see the old file or
    the new one, never a part. The file gets the permissions of an ordinary new file (the user's umask)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes it private (0600)
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_json_atomic(path: str | os.PathLike, payload, indent: int | None = None) -> Path:
    """Strict JSON (NaN and infinities are an error, not the non-standard ``NaN``), written atomically."""
    text = json.dumps(payload, indent=indent, allow_nan=False)
    return atomic_write(path, lambda f: f.write(text))


def remove_stale_temp_files(folder: str | os.PathLike) -> list[Path]:
    """Remove the temp files that a killed ``atomic_write`` left in ``folder``; returns them."""
    stale = [p for p in Path(folder).glob(f".*{TEMP_SUFFIX}") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


def beside(checkpoint: str | os.PathLike, kind: str) -> Path:
    """The settings of ``kind`` chosen for a checkpoint, a JSON file in its folder: ``default.weights.pt`` ->
    ``default.{kind}.json`` (``recovery``: the switch; ``policy``: the planner's inference options)."""
    checkpoint = Path(checkpoint)
    stem = checkpoint.name.removesuffix(".pt").removesuffix(".weights")
    return checkpoint.with_name(f"{stem}.{kind}.json")


def write_beside(checkpoint: str | os.PathLike, kind: str, settings: dict, **provenance) -> Path:
    """``settings`` of ``kind`` chosen for ``checkpoint``, written beside it (atomically) with how they were chosen."""
    return write_json_atomic(beside(checkpoint, kind), {kind: settings, **provenance}, indent=2)


def read_beside(checkpoint: str | os.PathLike | None, kind: str) -> dict:
    """The settings of ``kind`` saved beside ``checkpoint`` by ``write_beside`` ({} when there are none). A file
    that holds no such object is a DataError naming it; what the fields may be is the caller's to check."""
    path = None if checkpoint is None else beside(checkpoint, kind)
    if path is None or not path.is_file():
        return {}
    try:
        settings = json.loads(path.read_text())[kind]
        if not isinstance(settings, dict):
            raise TypeError(f"{kind!r} holds a {type(settings).__name__}, not an object")
    except (ValueError, KeyError, TypeError) as err:
        raise DataError(str(path), kind, f"not a {kind} settings file ({type(err).__name__}: {err})") from None
    return settings
