import json

import pytest

from stratxplore.cli import main
from stratxplore.cli.main import build_parser


def _subcommands(parser, prefix=()):
    for action in parser._actions:
        if action.__class__.__name__ == "_SubParsersAction":
            for name, sub in action.choices.items():
                yield prefix + (name,)
                yield from _subcommands(sub, prefix + (name,))


@pytest.mark.parametrize("command", list(_subcommands(build_parser())))
def test_every_subcommand_has_help(command, capsys):
    with pytest.raises(SystemExit) as exit_:
        main([*command, "--help"])
    assert exit_.value.code == 0 and "usage: stratxplore" in capsys.readouterr().out


def test_r4r_stats_line(capsys):
    assert main(["data", "r4r", "--split", "val_seen", "--stats"]) == 0
    stats = json.loads(capsys.readouterr().out.strip())
    assert stats["paths"] == 115 and stats["instructions"] == 1035


def test_run_then_evaluate_json(tmp_path, capsys):
    out = tmp_path / "pred.json"
    assert main(["run", "--agent", "shortest", "--split", "val_seen", "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["evaluate", "--split", "val_seen", str(out), "--json", "--require-all"]) == 0
    line = json.loads(capsys.readouterr().out.strip())
    assert set(line) == {"tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw", "cls", "episodes"}
    assert line["sr"] == 100 and line["episodes"] == 1021


def test_evaluate_reports_missing_episodes_and_errors(tmp_path, capsys):
    pred = tmp_path / "pred.json"
    pred.write_text(json.dumps([]))
    assert main(["evaluate", "--split", "val_seen", str(pred)]) == 0
    assert "1021 of 1021 episodes have no prediction" in capsys.readouterr().err
    assert main(["evaluate", "--split", "val_seen", str(pred), "--require-all"]) == 1
    assert "episodes have no prediction" in capsys.readouterr().err
    pred.write_text(json.dumps([{"instr_id": "nope_0", "trajectory": [["x", 0, 0]]}]))
    assert main(["evaluate", "--split", "val_seen", str(pred)]) == 1
    assert "record 0 (instr_id nope_0): unknown instr_id" in capsys.readouterr().err


def test_data_check_command(capsys):
    assert main(["data", "check", "--quiet"]) == 0
    assert "all files match" in capsys.readouterr().out
