"""The house a newcomer reads: results/INDEX.md is what results/index.yaml says, lists every study folder and only
real ones, and each of its commands is one the CLI takes; the studies are registered objects the CLI is built
from, and no subcommand has more than 20 flags."""

import argparse
import dataclasses
import re
import shlex
from pathlib import Path

import pytest

from stratxplore.cli.main import build_parser, parse
from stratxplore.experiments.index import load_index, render_index, study_folders
from stratxplore.experiments.study import STUDIES

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "results"
CHECKPOINT = RESULTS / "checkpoints" / "default.weights.pt"
ENTRIES = load_index(RESULTS / "index.yaml")


def test_the_index_is_generated_from_its_yaml():
    assert (RESULTS / "INDEX.md").read_text() == render_index(ENTRIES), "run python tools/results_index.py"


def test_every_study_folder_is_listed_once_and_every_listed_one_holds_a_study():
    listed = [e.folder for e in ENTRIES]
    assert len(listed) == len(set(listed))
    assert sorted(listed) == study_folders(RESULTS)
    for e in ENTRIES:
        folder = RESULTS / e.folder
        assert (folder / "table.md").is_file() or any(folder.glob("*.json")), e.folder


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.command], ids=lambda e: e.folder)
def test_every_listed_command_is_one_the_cli_takes(entry):
    argv = shlex.split(entry.command)
    assert argv[0] == "stratxplore"
    # a checkpoint of a run folder (not committed) stands in as the committed one: its flags are what is checked
    argv = [str(CHECKPOINT) if re.fullmatch(r"runs/.*\.pt", a) else a for a in argv[1:]]
    args = parse(build_parser(), argv)
    assert args.func is not None
    if "--out" in argv:
        assert Path(argv[argv.index("--out") + 1]) == Path("results") / entry.folder


@pytest.mark.parametrize("entry", [e for e in ENTRIES if e.script], ids=lambda e: e.folder)
def test_every_listed_script_is_kept_beside_its_study(entry):
    kept = [RESULTS / entry.folder / "run.sh", RESULTS / "common" / entry.script,
            *(RESULTS / f.folder / "run.sh" for f in ENTRIES if f.script == entry.script)]
    assert any(p.is_file() for p in kept), entry.script


def test_a_bad_index_names_its_entry(tmp_path):
    from stratxplore.data.errors import DataError

    bad = tmp_path / "index.yaml"
    bad.write_text("r2r: {title: x, status: finished, command: stratxplore study r2r}\n")
    with pytest.raises(DataError, match="r2r.*status must be one of"):
        load_index(bad)
    bad.write_text("r2r: {title: x, status: current}\n")
    with pytest.raises(DataError, match="give a command or a script"):
        load_index(bad)


def _leaves(parser, prefix=()):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield " ".join(prefix), parser
    for action in subs:
        for name, child in action.choices.items():
            yield from _leaves(child, (*prefix, name))


def test_no_subcommand_has_more_than_20_flags():
    counts = {name: sum(1 for a in p._actions if a.option_strings and not isinstance(a, argparse._HelpAction))
              for name, p in _leaves(build_parser())}
    assert counts and max(counts.values()) <= 20, {k: v for k, v in counts.items() if v > 20}


def test_every_registered_study_is_a_subcommand_built_from_its_fields():
    commands = dict(_leaves(build_parser()))
    assert {"r2r", "r4r", "kidnap", "recovery", "calibrate", "ablations", "planner", "confidence"} <= set(STUDIES)
    for name, cls in STUDIES.items():
        parser = commands[f"study {name}"]
        flags = {s for a in parser._actions for s in a.option_strings}
        for field in dataclasses.fields(cls):
            if field.name != "agents":
                flag = field.metadata.get("flag") or "--" + field.name.replace("_", "-")
                assert flag in flags or f"--no-{flag[2:]}" in flags, (name, field.name)


def test_a_command_line_builds_the_study_its_fields_describe():
    from stratxplore.experiments.studies import KidnapStudy

    args = parse(build_parser(), ["study", "kidnap", "--checkpoint", str(CHECKPOINT), "--seeds", "4", "5",
                                  "--scenarios", "close", "--agents", "neural", "--episodes", "7",
                                  "--switch", "confidence_threshold=0.2", "--planner", "opening_prior=0"])
    study = args.built
    assert isinstance(study, KidnapStudy)
    assert (study.seeds, study.scenarios, study.kidnapped, study.episodes) == ((4, 5), ("close",), ("neural",), 7)
    assert study.agents.switch == {"confidence_threshold": 0.2} and study.agents.planner.opening_prior == 0.0
    assert study == dataclasses.replace(KidnapStudy(agents=study.agents), seeds=(4, 5), scenarios=("close",),
                                        kidnapped=("neural",), episodes=7)
    assert study.out(None) == Path("results/kidnap")
