"""The episodes of a task split: R2R as released, R4R generated from R2R on the scans' graphs."""

from collections.abc import Mapping

from ..data.errors import DataError
from ..data.r2r import R2R_SPLITS, Episode, episodes, load_r2r, parse_paths
from ..data.r4r import generate_r4r
from ..data.source import DataSource
from .graph import NavGraph

DATASETS = ("r2r", "r4r")


def load_task(dataset: str, split: str, source: DataSource, graphs: Mapping[str, NavGraph]) -> list[Episode]:
    if dataset == "r2r":
        return episodes(load_r2r(source, split))
    if dataset == "r4r":
        if split == "test":
            raise DataError(f"R4R {split}", None, "R4R needs reference paths; the R2R test split has none")
        records = generate_r4r(load_r2r(source, split), graphs)
        return episodes(parse_paths(records, f"R4R {split} (generated)"))
    raise DataError(dataset, None, f"unknown dataset (known: {', '.join(DATASETS)})")


__all__ = ["DATASETS", "R2R_SPLITS", "load_task"]
