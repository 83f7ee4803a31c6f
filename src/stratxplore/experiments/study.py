"""What a study is: a frozen dataclass of its options with ``run`` (its figures, as JSON) and ``render`` (its table
in Markdown), registered by name. ``stratxplore study NAME`` is built from the fields (``cli/studies.py``): each
field is a flag, its ``metadata`` the flag's help, type and choices; the agents a study runs come from the shared
``AgentOptions`` group. A study writes one folder: ``OUT/table.md``, ``OUT/result.json``, and what else it draws.
"""

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar

from ..agents.factory import AgentFactory, AgentOptions
from ..data.io import atomic_write, write_json_atomic
from ..data.source import DataSource
from ..env.graph import GraphStore

TABLE, RESULT = "table.md", "result.json"


@dataclass(frozen=True)
class Context:
    """What a study runs against: the data, the agents' factory, where it writes, and whether it shows progress."""

    source: DataSource
    graphs: GraphStore
    factory: AgentFactory
    out: Path | None = None
    progress: bool = True


@dataclass(frozen=True)
class Study:
    """The base of every registered study. ``agents`` says how its agents are made; ``uses`` which of the shared
    agent options it reads (the CLI offers only those): "planner" (checkpoint, features, device, planner
    settings), "heuristic" (embedding, seed), "switch" (the recovery switch and the released variant)."""

    name: ClassVar[str]
    help: ClassVar[str]
    uses: ClassVar[tuple[str, ...]] = ("planner", "heuristic", "switch")
    reads_saved_switch: ClassVar[bool] = True  # runs the switch chosen for a checkpoint (else ``--paper-switch``)
    default_out: ClassVar[str | None] = None  # where it writes unless told (None: it prints only)

    agents: AgentOptions = AgentOptions()

    def run(self, context: Context) -> dict:
        raise NotImplementedError

    def render(self, result: dict) -> str:
        raise NotImplementedError

    def out(self, given: Path | None) -> Path | None:
        """Where this study writes: ``given``, else its default (a study may choose it from its options)."""
        return given if given is not None else (Path(self.default_out) if self.default_out else None)

    def write(self, out: Path, result: dict, table: str) -> None:
        """The table and the figures, each atomically; a study that draws adds its pictures."""
        write_json_atomic(out / RESULT, result, indent=2)
        atomic_write(out / TABLE, lambda f: f.write(table + "\n"))


STUDIES: dict[str, type[Study]] = {}


def register(cls: type[Study]) -> type[Study]:
    """Add a study to ``STUDIES`` under its ``name`` (one study per name)."""
    if cls.name in STUDIES:
        raise ValueError(f"two studies named {cls.name!r}: {STUDIES[cls.name].__name__} and {cls.__name__}")
    STUDIES[cls.name] = cls
    return cls


def option(default: Any = dataclasses.MISSING, help: str = "", *, metavar: str | None = None,
           distinct: bool = False, flag: str | None = None) -> Any:
    """A study field that is also a flag, ``--name-with-dashes``, parsed and checked by its type, with its help;
    a tuple field takes several values (``distinct``: no value twice); ``flag``: another name for the flag."""
    metadata = {"help": help, "metavar": metavar, "distinct": distinct, "flag": flag}
    if isinstance(default, (list, dict, set)):
        raise TypeError("a study option's default must be immutable (a tuple, not a list)")
    return dataclasses.field(default=default, metadata=metadata)


def run_study(study: Study, source: DataSource, graphs: GraphStore, out: Path | None = None,
              progress: bool = True) -> tuple[dict, str]:
    """Run ``study``, write its folder (``out``, else its default) and return its figures and table."""
    out = study.out(out)
    context = Context(source, graphs, AgentFactory(source, graphs, study.agents), out, progress)
    result = study.run(context)
    table = study.render(result)
    if out is not None:
        study.write(out, result, table)
    return result, table
