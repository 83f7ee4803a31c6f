"""Room-to-Room paths and episodes (``r2r/R2R_<split>.json``), validated on load.

An R2R path carries three instructions; an *episode* is one of them, named ``f"{path_id}_{k}"``. The ``train``
split is the released train less the selection split's houses (``heldout``, data/heldout.py), which are read from
the same file; REVERIE's train leaves them out too.
"""

import math
from collections.abc import Callable, Container, Sequence
from dataclasses import dataclass

from .errors import DataError
from .heldout import HELDOUT_SCANS
from .source import DataSource

R2R_SPLITS = ("train", "heldout", "val_seen", "val_unseen", "test")
TRAINING_SPLITS = ("train",)  # the splits a run may learn from: never the selection split


@dataclass(frozen=True)
class NavPath:
    """One reference path with its instructions (an R2R record, or a generated R4R one)."""

    path_id: int | str
    scan: str
    path: tuple[str, ...]  # reference viewpoints; for the test split only the start
    heading: float  # start heading, radians clockwise from +y
    instructions: tuple[str, ...]
    distance: float | None = None  # reference length in metres (absent in test)


@dataclass(frozen=True)
class Episode:
    instr_id: str
    scan: str
    path_id: int | str
    path: tuple[str, ...]
    heading: float
    instruction: str
    distance: float | None = None

    @property
    def start(self) -> str:
        return self.path[0]

    @property
    def goal(self) -> str:
        return self.path[-1]


def r2r_file(split: str) -> str:
    """The released file a split is read from (``heldout``: train's)."""
    return f"r2r/R2R_{'train' if split == 'heldout' else split}.json"


def load_r2r(source: DataSource, split: str) -> list[NavPath]:
    if split not in R2R_SPLITS:
        raise DataError(str(source.root / "r2r"), None, f"unknown R2R split {split!r} (known: {', '.join(R2R_SPLITS)})")
    paths = load_released(source, r2r_file(split))
    if split == "heldout":
        return [p for p in paths if p.scan in HELDOUT_SCANS]
    if split == "train":
        return [p for p in paths if p.scan not in HELDOUT_SCANS]
    return paths


def load_released(source: DataSource, rel: str) -> list[NavPath]:
    """Every path of a released R2R file, as published (train with its held-out houses)."""
    return parse_paths(source.read_json(rel), str(source.path(rel)))


def parse_paths(records, where: str) -> list[NavPath]:
    if not isinstance(records, list):
        raise DataError(where, None, "expected a JSON list of paths")
    out, seen = [], set()
    for i, rec in enumerate(records):
        out.append(_parse_path(rec, i, where))
        if out[-1].path_id in seen:
            raise DataError(where, f"record {i} (path_id {out[-1].path_id})", "duplicate path_id")
        seen.add(out[-1].path_id)
    return out


def check_references(paths: Sequence[NavPath], viewpoints: Callable[[str], Container[str]], where: str) -> None:
    """Every path's scan is known and every viewpoint of its reference path is an included viewpoint of that scan
    (``viewpoints(scan)`` gives them and raises ``DataError`` for an unknown scan)."""
    for i, p in enumerate(paths):
        record = f"record {i} (path_id {p.path_id})"
        try:
            known = viewpoints(p.scan)
        except DataError as err:
            raise DataError(where, record, f"scan {p.scan!r}: {err.problem}") from None
        for k, v in enumerate(p.path):
            if v not in known:
                raise DataError(where, record, f"path[{k}]: viewpoint {v!r} is not an included viewpoint of scan "
                                f"{p.scan}")


def episodes(paths: list[NavPath]) -> list[Episode]:
    """One episode per instruction, ``instr_id = f"{path_id}_{k}"``."""
    return [
        Episode(f"{p.path_id}_{k}", p.scan, p.path_id, p.path, p.heading, text, p.distance)
        for p in paths
        for k, text in enumerate(p.instructions)
    ]


def load_episodes(source: DataSource, split: str) -> list[Episode]:
    return episodes(load_r2r(source, split))


def _parse_path(rec, i: int, where: str) -> NavPath:
    def fail(problem: str):
        pid = rec.get("path_id") if isinstance(rec, dict) else None
        raise DataError(where, f"record {i}" + (f" (path_id {pid})" if pid is not None else ""), problem)

    if not isinstance(rec, dict):
        fail("is not a JSON object")
    for key in ("scan", "path_id", "path", "heading", "instructions"):
        if key not in rec:
            fail(f"missing field {key!r}")
    if not isinstance(rec["path_id"], (int, str)) or isinstance(rec["path_id"], bool):
        fail("'path_id' must be an integer or a string")
    if not isinstance(rec["scan"], str) or not rec["scan"]:
        fail("'scan' must be a non-empty string")
    _check_route(rec, fail)
    path, heading, instructions, distance = rec["path"], rec["heading"], rec["instructions"], rec.get("distance")
    return NavPath(rec["path_id"], rec["scan"], tuple(path), float(heading), tuple(instructions),
                   None if distance is None else float(distance))


def _check_route(rec: dict, fail) -> None:
    """The path, heading, instructions and distance of a record."""
    path = rec["path"]
    if not isinstance(path, list) or not path or not all(isinstance(v, str) and v for v in path):
        fail("'path' must be a non-empty list of viewpoint ids")
    heading = rec["heading"]
    if not isinstance(heading, (int, float)) or isinstance(heading, bool) or not math.isfinite(heading):
        fail("'heading' must be a finite number")
    instructions = rec["instructions"]
    if not isinstance(instructions, list) or not instructions or not all(isinstance(t, str) for t in instructions):
        fail("'instructions' must be a non-empty list of strings")
    distance = rec.get("distance")
    if distance is not None and (not isinstance(distance, (int, float)) or not math.isfinite(distance) or distance < 0):
        fail("'distance' must be a non-negative number")


REVERIE_SPLITS = ("train", "val_seen", "val_unseen", "test")


@dataclass(frozen=True)
class ReverieEpisode:
    """A REVERIE instruction: an R2R-style episode whose goal holds a target object."""

    episode: Episode
    object_id: str | None  # the target's object id at the goal viewpoint (None in the test split, which hides it)


def load_reverie(source: DataSource, split: str) -> list[ReverieEpisode]:
    if split not in REVERIE_SPLITS:
        raise DataError(str(source.root / "reverie"), None, f"unknown REVERIE split {split!r}")
    rel = f"reverie/REVERIE_{split}.json"
    where = str(source.path(rel))
    records = source.read_json(rel)
    if not isinstance(records, list):
        raise DataError(where, None, "expected a JSON list of REVERIE records")
    out = []
    for i, rec in enumerate(records):
        if not isinstance(rec, dict) or "id" not in rec or ("objId" not in rec and split != "test"):
            raise DataError(where, f"record {i}", "missing field 'objId' or 'id'")
        path = _parse_path(dict(rec, path_id=rec["id"]), i, where)
        if split == "train" and path.scan in HELDOUT_SCANS:
            continue
        out.extend(ReverieEpisode(Episode(f"{rec['id']}_{k}", path.scan, rec["id"], path.path, path.heading, text),
                                  None if rec.get("objId") is None else str(rec["objId"]))
                   for k, text in enumerate(path.instructions))
    return out
