"""The episodes of a task split: R2R as released, R4R generated from R2R on the scans' graphs."""

import random
from collections.abc import Mapping

from ..data.errors import DataError
from ..data.r2r import R2R_SPLITS, Episode, check_references, episodes, load_r2r, parse_paths, r2r_file
from ..data.r4r import generate_r4r
from ..data.source import DataSource
from .graph import NavGraph

DATASETS = ("r2r", "r4r")
# Actions before an episode is stopped, per task: R4R's reference paths have 11 moves on average, R2R's 5.
STEP_LIMIT = {"r2r": 15, "r4r": 30}


def fixed_sample(pool: list[Episode], n: int | None) -> list[Episode]:
    """A fixed random sample of ``n`` episodes of ``pool`` (the same in every run and study), or all of them."""
    return pool if n is None or n >= len(pool) else random.Random(0).sample(pool, n)


def load_task(dataset: str, split: str, source: DataSource, graphs: Mapping[str, NavGraph]) -> list[Episode]:
    """The episodes of a split; every reference viewpoint is checked against its scan's graph."""
    if dataset not in DATASETS:
        raise DataError(dataset, None, f"unknown dataset (known: {', '.join(DATASETS)})")
    if dataset == "r4r" and split == "test":
        raise DataError(f"R4R {split}", None, "R4R needs reference paths; the R2R test split has none")
    paths = load_r2r(source, split)
    check_references(paths, lambda scan: graphs[scan].index, str(source.path(r2r_file(split))))
    if dataset == "r2r":
        return episodes(paths)
    records = generate_r4r(paths, graphs)
    return episodes(parse_paths(records, f"R4R {split} (generated)"))


__all__ = ["DATASETS", "R2R_SPLITS", "STEP_LIMIT", "load_task"]
