"""Atomic writes: a temp file in the target's folder, then a rename, so a crash never leaves half a file; and one
writer per output: a lock beside it, so a second writer stops at once with the first one named."""

import errno
import fcntl
import json
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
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
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TEMP_SUFFIX)
    except OSError as err:
        raise write_error(path, err) from None
    try:
        os.fchmod(fd, 0o666 & ~_umask())  # mkstemp makes it private (0600)
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as err:
        Path(tmp).unlink(missing_ok=True)
        cause = os_error(err)
        if cause is not None:
            raise write_error(path, cause) from None
        raise
    return path


def os_error(err: BaseException) -> OSError | None:
    """The operating system's error behind ``err``: itself, or the one a library wrapped (``torch.save`` turns a
    full disk into a RuntimeError whose context is the OSError)."""
    while err is not None:
        if isinstance(err, OSError) and err.errno is not None:
            return err
        err = err.__cause__ or err.__context__
    return None


def write_error(path: Path, err: OSError) -> DataError:
    """A failed write as one line naming the file; the file as it was is kept (the write went to a temp file)."""
    hint = {errno.ENOSPC: "; free some space or write elsewhere", errno.EDQUOT: "; free some space or write "
            "elsewhere", errno.EROFS: "; write elsewhere", errno.EACCES: "; write elsewhere"}.get(err.errno, "")
    return DataError(str(path), None, f"cannot be written ({os.strerror(err.errno)}); it is left as it was{hint}")


def write_json_atomic(path: str | os.PathLike, payload, indent: int | None = None) -> Path:
    """Strict JSON (NaN and infinities are an error naming the field, not the non-standard ``NaN``), written
    atomically."""
    bad = non_finite(payload)
    if bad is not None:
        raise DataError(str(path), bad[0], f"holds {bad[1]}, which JSON cannot hold; nothing was written there")
    text = json.dumps(payload, indent=indent, allow_nan=False)
    return atomic_write(path, lambda f: f.write(text))


def non_finite(payload, at: str = "") -> tuple[str, float] | None:
    """(the first field of ``payload`` that holds a NaN or an infinity, e.g. ``results.val_seen[2].spl``, the
    value), or None."""
    if isinstance(payload, float):
        return None if math.isfinite(payload) else (at or "the value", payload)
    if isinstance(payload, dict):
        items = ((f"{at}.{k}" if at else str(k), v) for k, v in payload.items())
    elif isinstance(payload, (list, tuple)):
        items = ((f"{at}[{i}]", v) for i, v in enumerate(payload))
    else:
        return None
    for where, value in items:
        found = non_finite(value, where)
        if found is not None:
            return found
    return None


_HELD: set[str] = set()  # the locks this process holds


def lock_path(path: str | os.PathLike) -> Path:
    """Where the lock of an output (a file or a run folder) is: ``F.lock`` beside it."""
    path = Path(path)
    return path.with_name(path.name + ".lock")


@contextmanager
def exclusive(path: str | os.PathLike, wait: bool = False) -> Iterator[Path]:
    """Hold the lock of the output ``path`` while it is written: a second writer of the same output (another
    process) gets a DataError naming the one that holds it, before it has touched anything (``wait``: it waits
    for the lock instead, for short writes such as a cache's). The lock is an ``flock`` on ``F.lock``, so a writer
    that dies (a kill, a crash) releases it; the file goes when released."""
    lock = lock_path(path)
    key = os.path.abspath(lock)
    if key in _HELD:  # this process holds it already (a command's lock, then its library's): one writer still
        yield lock
        return
    try:
        lock.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise write_error(Path(path), err) from None
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
        except OSError as err:
            raise write_error(Path(path), err) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            holder = os.pread(fd, 1024, 0).decode(errors="replace").strip() or "another process"
            os.close(fd)
            raise DataError(str(path), None, f"is being written by {holder} (lock {lock}); wait for it to end, "
                            "or write elsewhere") from None
        try:  # the lock's file may have been released and removed between our open and our flock: take it again
            if os.fstat(fd).st_ino == os.stat(lock).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    _HELD.add(key)
    try:
        command = " ".join([Path(sys.argv[0]).name, *sys.argv[1:]])[:300]
        try:  # who holds it, for the message of a second writer; a full disk may not take even this
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()} ({command})".encode(), 0)
        except OSError:
            pass
        yield lock
    finally:
        _HELD.discard(key)
        lock.unlink(missing_ok=True)
        os.close(fd)


def remove_stale_temp_files(folder: str | os.PathLike) -> list[Path]:
    """Remove the temp files that a killed ``atomic_write`` left in ``folder``; returns them."""
    stale = [p for p in Path(folder).glob(f".*{TEMP_SUFFIX}") if p.is_file()]
    for p in stale:
        p.unlink(missing_ok=True)
    return stale


# What is chosen for a checkpoint after training, one section each of the file beside it: the planner's inference
# options (``policy``), the recovery switch (``recovery``) and the learned switch's model (``switch``).
SECTIONS = ("policy", "recovery", "switch")


def settings_path(checkpoint: str | os.PathLike) -> Path:
    """The settings file of a checkpoint, in its folder: ``default.weights.pt`` -> ``default.settings.json``."""
    return legacy_settings_path(checkpoint, "settings")


def legacy_settings_path(checkpoint: str | os.PathLike, kind: str) -> Path:
    """Where a checkpoint from before the one settings file kept section ``kind``: ``default.recovery.json``."""
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(f"{checkpoint.name.removesuffix('.pt').removesuffix('.weights')}.{kind}.json")


def settings_file(checkpoint: str | os.PathLike, kind: str) -> Path:
    """The file section ``kind`` of a checkpoint's settings is read from (what an error about it names): the settings
    file, or for a checkpoint from before it, its file of that section where there is one."""
    path, old = settings_path(checkpoint), legacy_settings_path(checkpoint, kind)
    return old if not path.is_file() and old.is_file() else path


def read_settings(checkpoint: str | os.PathLike | None) -> dict:
    """Every section saved beside ``checkpoint`` ({} when none), each ``{"settings": {...}, how it was chosen}``.
    A checkpoint from before the one file has a file per section (``default.recovery.json``), read as its
    section. A file that is not such an object is a DataError naming it and the section."""
    if checkpoint is None:
        return {}
    path = settings_path(checkpoint)
    if path.is_file():
        payload = _json_object(path, None)
        for kind, section in payload.items():
            if kind not in SECTIONS:
                raise DataError(str(path), kind, f"not a section of a settings file (those are: {', '.join(SECTIONS)})")
            if not isinstance(section, dict) or not isinstance(section.get("settings"), dict):
                raise DataError(str(path), kind, "a section is an object with its settings (an object) and how they "
                                "were chosen")
        return payload
    legacy = {}
    for kind in SECTIONS:
        old = legacy_settings_path(checkpoint, kind)
        if old.is_file():
            payload = _json_object(old, kind)
            if not isinstance(payload.get(kind), dict):
                raise DataError(str(old), kind, f"not a {kind} settings file ({kind!r} holds no object)")
            legacy[kind] = {"settings": payload.pop(kind), **payload}
    return legacy


def _json_object(path: Path, record: str | None) -> dict:
    try:
        payload = json.loads(path.read_text())
    except (OSError, ValueError) as err:
        raise DataError(str(path), record, f"not a settings file ({type(err).__name__}: {err})") from None
    if not isinstance(payload, dict):
        raise DataError(str(path), record, "not a settings file (a JSON object)")
    return payload


def write_beside(checkpoint: str | os.PathLike, kind: str, settings: dict, **provenance) -> Path:
    """``settings`` of section ``kind`` chosen for ``checkpoint``, with how they were chosen, written into its
    settings file (atomically, the other sections kept; a checkpoint's older per-section files become the one)."""
    if kind not in SECTIONS:
        raise ValueError(f"unknown settings section {kind!r} (known: {', '.join(SECTIONS)})")
    path = settings_path(checkpoint)
    with exclusive(path, wait=True):
        payload = {**read_settings(checkpoint), kind: {"settings": settings, **provenance}}
        write_json_atomic(path, {k: payload[k] for k in SECTIONS if k in payload}, indent=2)
        for old in SECTIONS:
            legacy_settings_path(checkpoint, old).unlink(missing_ok=True)
    return path


def read_beside(checkpoint: str | os.PathLike | None, kind: str) -> dict:
    """The settings of section ``kind`` saved beside ``checkpoint`` ({} when there are none); what the fields may
    be is the caller's to check."""
    return read_settings(checkpoint).get(kind, {}).get("settings", {})


def read_provenance(checkpoint: str | os.PathLike | None, kind: str) -> dict:
    """How the settings of section ``kind`` were chosen (the section less its settings; {} when none)."""
    return {k: v for k, v in read_settings(checkpoint).get(kind, {}).items() if k != "settings"}


