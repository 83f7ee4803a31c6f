"""``results/INDEX.md``: every study folder of ``results/`` with its status and the command that reproduces it,
written from ``results/index.yaml`` (``python tools/results_index.py``; a test checks that the two agree and that
every folder and every command is real)."""

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import yaml

from ..data.errors import DataError
from ..data.fields import check_fields

STATUSES = ("current", "superseded", "not adopted")
TAG = "lab-scripts-2026-12-23"  # where the scripts of ``script:`` entries ran, at results/<script>
PREVIOUS = "51930cf"  # the last commit whose default checkpoint predates the pipeline's
NOT_STUDIES = ("checkpoints", "common", "report")  # folders of results/ that hold no study


@dataclass(frozen=True)
class Entry:
    folder: str
    title: str
    status: Literal["current", "superseded", "not adopted"]
    command: str | None = None  # a stratxplore command of this version
    script: str | None = None  # a script of tag TAG (results/<script> there)
    note: str | None = None

    def __post_init__(self):
        check_fields(self)
        if (self.command is None) == (self.script is None):
            raise ValueError(f"{self.folder}: give a command or a script, one of them")

    @property
    def reproduce(self) -> str:
        if self.command:
            return f"`{self.command}`"
        return f"`bash results/{self.script}` at tag `{TAG}`"


def load_index(path: Path) -> list[Entry]:
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise DataError(str(path), None, f"cannot read the index ({err})") from None
    entries = []
    for folder, fields in raw.items():
        try:
            entries.append(Entry(folder, **fields))
        except (TypeError, ValueError) as err:
            raise DataError(str(path), folder, str(err)) from None
    return entries


def study_folders(results: Path) -> list[str]:
    return sorted(p.name for p in results.iterdir() if p.is_dir() and p.name not in NOT_STUDIES)


def render_index(entries: list[Entry]) -> str:
    lines = ["# Results", "",
             "Every study, one folder each (`table.md`, `result.json`, and what it drew or ran). Generated from "
             "`index.yaml` by `python tools/results_index.py`; do not edit by hand. **current**: the figures the "
             "README and the committed checkpoints stand on; **superseded**: replaced by a later run, kept for the "
             "comparison; **not adopted**: an option measured and left off. Each folder's `README.md` tells the story "
             f"of the runs; a script entry ran at tag `{TAG}` with that version's command line. A superseded or "
             "not-adopted command ran on the checkpoint of its day: the one before the pipeline's is "
             f"`git show {PREVIOUS}:results/checkpoints/default.weights.pt`.", ""]
    for status in STATUSES:
        rows = [e for e in entries if e.status == status]
        lines += [f"## {status.capitalize()} ({len(rows)})", "", "| study | what | reproduce |", "|---|---|---|"]
        for e in rows:
            note = f" ({e.note})" if e.note else ""
            lines.append(f"| [{e.folder}]({e.folder}/) | {e.title}{note} | {e.reproduce} |")
        lines.append("")
    return "\n".join(lines)
