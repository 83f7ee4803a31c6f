"""``stratxplore data check``: every file's checksum and schema, problems reported by file and record."""

from collections.abc import Callable

from tqdm import tqdm

from .connectivity import connectivity_file, load_connectivity
from .errors import DataError
from .objects import OBJECTS_FILE, load_objects
from .r2r import R2R_SPLITS, REVERIE_SPLITS, check_references, load_released, load_reverie, r2r_file
from .source import DataSource


def check_data(source: DataSource, progress: bool = True) -> list[str]:
    """Problems found (empty when all is well)."""
    checks: list[tuple[str, Callable[[], object]]] = [
        (connectivity_file(scan), lambda s=scan: load_connectivity(source, s)) for scan in source.scans()
    ]
    viewpoints: dict[str, frozenset[str]] = {}

    def included(scan: str) -> frozenset[str]:
        if scan not in viewpoints:
            viewpoints[scan] = frozenset(load_connectivity(source, scan).ids)
        return viewpoints[scan]

    def references(rel: str) -> None:  # every record of the released file (train holds heldout's too)
        check_references(load_released(source, rel), included, str(source.path(rel)))

    checks += [(rel, lambda r=rel: references(r)) for rel in dict.fromkeys(map(r2r_file, R2R_SPLITS))]
    checks.append((OBJECTS_FILE, lambda: load_objects(source)))
    checks += [(f"reverie/REVERIE_{split}.json", lambda s=split: load_reverie(source, s)) for split in REVERIE_SPLITS]

    sums = source.checksums()
    problems = []
    for rel, load in tqdm(checks, desc="data check", unit="file", disable=not progress, leave=False):
        if not source.exists(rel):
            problems.append(f"{source.root / rel}: file not found")
            continue
        try:
            digest = source.sha256(rel)
            if rel not in sums:
                problems.append(f"{source.path(rel)}: no checksum listed in SHA256SUMS")
            elif digest != sums[rel]:
                problems.append(f"{source.path(rel)}: sha256 {digest[:12]}... does not match SHA256SUMS "
                                f"{sums[rel][:12]}...")
            load()
        except DataError as err:
            problems.append(str(err))
    return problems
