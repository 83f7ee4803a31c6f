"""Feature stores in the field's HDF5 layouts, so real image features drop in unchanged.

- View features (DUET/HAMT): one dataset per viewpoint, key ``f"{scan}_{viewpoint}"``, shape (36, D).
- Patch features with depth (BEVBert): the same keys, (12, P, D) patch features in one file and (12, h, w) depth
  in another.

Reads are memory-mapped where the datasets allow it (contiguous, uncompressed: what ``write_view_features``
writes), which makes a read a slice of the page cache; other files fall back to h5py reads.
"""

import json
import os
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from ..data.errors import DataError, NotFound
from ..data.fields import FLOAT32_MAX
from ..data.io import exclusive, write_json_atomic


def _open(path: Path):
    import h5py

    try:
        return h5py.File(path, "r")
    except FileNotFoundError:
        raise DataError(str(path), None, "file not found") from None
    except OSError as err:
        raise DataError(str(path), None, f"not a readable HDF5 file ({err}); truncated or corrupt?") from None


class FeatureStore:
    """``store[f"{scan}_{viewpoint}"]`` or ``store.get(scan, viewpoint)``: a (36, D) float array."""

    def __init__(self, path: str | os.PathLike, views: int = 36):
        import h5py

        self.path = Path(path)
        self._file = _open(self.path)
        self.keys = sorted(self._file.keys())
        if not self.keys:
            raise DataError(str(self.path), None, "the store holds no viewpoint")
        first = self._file[self.keys[0]]
        if not isinstance(first, h5py.Dataset) or first.ndim != 2 or first.shape[0] != views:
            shape = first.shape if isinstance(first, h5py.Dataset) else "a group"
            raise DataError(str(self.path), f"key {self.keys[0]}", f"{shape}, expected shape ({views}, D)")
        self.shape, self.dtype = first.shape, first.dtype
        self.dim = self.shape[1]
        for key in self.keys:  # metadata only: every dataset's shape and type are known before any is read
            ds = self._file[key]
            if not isinstance(ds, h5py.Dataset) or ds.shape != self.shape or ds.dtype.kind != "f":
                what = f"shape {ds.shape}, dtype {ds.dtype}" if isinstance(ds, h5py.Dataset) else "a group"
                raise DataError(str(self.path), f"key {key}", f"{what}; every viewpoint must be a float array of "
                                f"shape {self.shape} like {self.keys[0]}")
        self._views = self._memory_map()
        self._checked: set[str] = set()

    def __contains__(self, key: str) -> bool:
        return key in self._file

    def __len__(self) -> int:
        return len(self.keys)

    def get(self, scan: str, viewpoint: str) -> np.ndarray:
        return self[f"{scan}_{viewpoint}"]

    def __getitem__(self, key: str) -> np.ndarray:
        if self._views is not None:
            arr = self._views.get(key)
        else:
            arr = self._file[key][()] if key in self._file else None
        if arr is None:
            raise NotFound(str(self.path), f"key {key}", "no features for this viewpoint in the store")
        if key not in self._checked:
            if not np.isfinite(arr).all():
                raise DataError(str(self.path), f"key {key}", "non-finite values (NaN or infinity)")
            if arr.dtype.itemsize > 4 and np.abs(arr).max(initial=0.0) > FLOAT32_MAX:  # the planner reads float32
                raise DataError(str(self.path), f"key {key}", "values beyond float32's range, which the planner "
                                "reads them in (they would be infinite)")
            self._checked.add(key)
        return arr

    def get_many(self, keys: Iterable[str]) -> np.ndarray:
        return np.stack([self[k] for k in keys])

    def _memory_map(self) -> dict[str, np.ndarray] | None:
        size = self.path.stat().st_size
        offsets = {}
        for key in self.keys:
            ds = self._file[key]
            offset = ds.id.get_offset()
            if ds.chunks is not None or ds.compression is not None or offset is None or ds.dtype != self.dtype:
                return None
            if offset + ds.size * ds.dtype.itemsize > size:
                raise DataError(str(self.path), f"key {key}", "dataset runs past the end of the file (truncated?)")
            offsets[key] = (offset, ds.shape)
        mm = np.memmap(self.path, mode="r", dtype=np.uint8)
        nbytes = int(np.prod(self.shape)) * self.dtype.itemsize
        return {k: mm[o:o + nbytes].view(self.dtype).reshape(shape) for k, (o, shape) in offsets.items()}

    def close(self) -> None:
        self._views = None
        self._file.close()


class PatchFeatureStore:
    """BEVBert-style inputs: ``store[key] -> (patches (12, P, D), depth (12, h, w))``."""

    def __init__(self, features: str | os.PathLike, depth: str | os.PathLike):
        self.features_path, self.depth_path = Path(features), Path(depth)
        self._features, self._depth = _open(self.features_path), _open(self.depth_path)

    def __contains__(self, key: str) -> bool:
        return key in self._features and key in self._depth

    def __getitem__(self, key: str) -> tuple[np.ndarray, np.ndarray]:
        for f, path in ((self._features, self.features_path), (self._depth, self.depth_path)):
            if key not in f:
                raise NotFound(str(path), f"key {key}", "no entry for this viewpoint in the store")
        patches, depth = self._features[key][()], self._depth[key][()]
        if patches.ndim != 3 or depth.ndim != 3 or patches.shape[0] != depth.shape[0]:
            raise DataError(str(self.features_path), f"key {key}",
                            f"patch features {patches.shape} and depth {depth.shape} must be (V, P, D) and (V, h, w)")
        if patches.shape[1] != depth.shape[1] * depth.shape[2]:
            raise DataError(str(self.features_path), f"key {key}",
                            f"{patches.shape[1]} patches but a {depth.shape[1]}x{depth.shape[2]} depth grid")
        if not (np.isfinite(patches).all() and np.isfinite(depth).all()):
            raise DataError(str(self.features_path), f"key {key}", "non-finite values")
        return patches, depth


def partial_path(path: str | os.PathLike) -> Path:
    path = Path(path)
    return path.with_name(path.name + ".partial")


def done_path(path: str | os.PathLike) -> Path:
    """The list of keys whose data an interrupted build has on disk (written after each flush)."""
    partial = partial_path(path)
    return partial.with_name(partial.name + ".done")


def completed_keys(path: str | os.PathLike) -> set[str]:
    """Keys an interrupted ``write_view_features`` into ``path`` finished (data flushed to the file)."""
    try:
        return set(json.loads(done_path(path).read_text()))
    except (OSError, ValueError, TypeError):
        return set()


def write_view_features(path: str | os.PathLike, keys: Sequence[str], compute: Callable[[str], np.ndarray], *,
                        attrs: dict | None = None, resume: bool = True, flush_every: int = 500,
                        progress: bool = False) -> int:
    """Write ``compute(key)`` (36, D) for every key into ``path``, atomically: the work goes to
    ``path + '.partial'``, renamed when complete. A build stopped at any moment (Ctrl-C, a kill) and run again
    continues it (``resume``) and ends with the same store as one uninterrupted build: a key counts as done only
    once its data has been flushed to the file and listed in ``path + '.partial.done'``; any other dataset found in
    the partial file is removed and written again, and a partial file that cannot be read is started anew. The
    partial file's ``attrs`` must match. One build writes a store at a time (``exclusive``: a second one stops at
    once, naming the first), and one that would not fit on its disk stops before it writes, naming the file: HDF5
    cannot be trusted past a failed write (a full disk ends in a crash and an unreadable file). Returns how many
    keys were computed and written."""
    path = Path(path)
    with exclusive(path):
        return _write_view_features(path, keys, compute, attrs or {}, resume, flush_every, progress)


def _write_view_features(path: Path, keys, compute, attrs: dict, resume: bool, flush_every: int,
                         progress: bool) -> int:
    import h5py

    partial, done_file = partial_path(path), done_path(path)
    done = _readable_done(partial, completed_keys(path) if resume else set())
    f = h5py.File(partial, "a" if done else "w")
    written, pending = 0, []

    def commit():
        f.flush()
        done.update(pending)
        pending.clear()
        write_json_atomic(done_file, sorted(done))

    with f:
        for k, v in attrs.items():
            if k in f.attrs and f.attrs[k] != v:
                raise DataError(str(partial), None, f"resuming a build with {k}={f.attrs[k]!r}, asked for {v!r}; "
                                "remove the partial file or pass the same settings")
            f.attrs[k] = v
        for key in list(f.keys()):
            if key not in done or not _complete(f[key]):  # being written when the build stopped
                del f[key]
                done.discard(key)
        done &= set(f.keys())
        todo = [k for k in keys if k not in done]
        for i, key in enumerate(tqdm(todo, desc="view features", unit="vp", disable=not progress)):
            value = np.asarray(compute(key))
            if i % flush_every == 0:  # room for the rest of the build, then for each batch before it starts
                _check_space(path, partial, value.nbytes, len(todo) - i if i == 0 else min(flush_every,
                                                                                           len(todo) - i))
            f.create_dataset(key, data=value)
            pending.append(key)
            written += 1
            if len(pending) >= flush_every:
                commit()
        commit()
    os.replace(partial, path)
    done_file.unlink(missing_ok=True)
    return written


def _readable_done(partial: Path, done: set[str]) -> set[str]:
    """``done`` where the partial file opens and lists its datasets, else nothing: a partial file killed
    mid-write, or left by a full disk, can be unreadable, and is started anew. Read-only, so that a damaged file
    is never written to."""
    import h5py

    if not done or not partial.is_file():
        return set()
    try:
        with h5py.File(partial, "r") as f:
            list(f.keys())
            return done
    except Exception:  # h5py raises OSError, RuntimeError or KeyError for a damaged file
        return set()


# An HDF5 dataset's own header and its entry in the root group, over its data: generous, measured at about 1 KiB.
DATASET_OVERHEAD = 4096
SPACE_MARGIN = 1 << 20


def _check_space(path: Path, partial: Path, nbytes: int, count: int) -> None:
    import shutil

    need = count * (nbytes + DATASET_OVERHEAD) + SPACE_MARGIN
    free = shutil.disk_usage(partial.parent).free
    if free < need:
        raise DataError(str(path), None, f"no room on its disk: {count} more viewpoints need about "
                        f"{need / 2**20:.1f} MiB, {free / 2**20:.1f} MiB are free; what was written is kept in "
                        f"{partial.name}, and the same command continues it once there is room")


def _complete(ds) -> bool:
    """A dataset whose storage was allocated and written (an interrupted write can leave one with none)."""
    import h5py

    return isinstance(ds, h5py.Dataset) and (ds.size == 0 or ds.id.get_storage_size() > 0)
