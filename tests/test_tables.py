"""A committed table is what its listed command writes, byte for byte (tools/check_tables.py)."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tool():
    spec = importlib.util.spec_from_file_location("check_tables", ROOT / "tools" / "check_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_command_s_output_folder_is_moved_to_the_scratch_one(tmp_path):
    tool = _tool()
    argv = tool.rerun("stratxplore study stopping --dataset r4r --episodes 9 --out results/stopping_r4r", tmp_path)
    assert argv[argv.index("--out") + 1] == str(tmp_path) and argv[-1] == "--quiet"
    assert tool.rerun("stratxplore study r2r", tmp_path)[-3:] == ["--out", str(tmp_path), "--quiet"]


@pytest.mark.slow
def test_the_committed_stopping_table_is_written_again_byte_for_byte(capsys):
    assert _tool().main(["stopping_r4r"]) == 0
    assert "stopping_r4r: the same, byte for byte" in capsys.readouterr().out


def _faked(tool, monkeypatch, tmp_path, folder: str, committed: str):
    """``tool`` over a results/ of one committed table, and a way to give its command what to write."""
    results = tmp_path / "results"
    (results / "checkpoints").mkdir(parents=True)
    (results / folder).mkdir()
    (results / folder / "table.md").write_text(committed)
    monkeypatch.setattr(tool, "RESULTS", results)

    def writes(table: str, then=lambda: None):
        def study(argv, **_):
            out = Path(argv[argv.index("--out") + 1])
            out.mkdir(parents=True, exist_ok=True)
            (out / "table.md").write_text(table)
            then()
            return tool.subprocess.CompletedProcess(argv, 0, "", "")
        monkeypatch.setattr(tool.subprocess, "run", study)

    return results, writes


def test_a_command_that_rewrites_a_settings_file_fails_with_its_table_still_compared(tmp_path, monkeypatch):
    tool = _tool()
    results, writes = _faked(tool, monkeypatch, tmp_path, "study", "| a |\n")
    settings = results / "checkpoints" / "x.settings.json"
    settings.write_text('{"recovery": "committed"}')
    writes("| a |\n", then=lambda: settings.write_text('{"recovery": "rewritten"}'))  # as a calibration saves
    same, line = tool.check("study", "stratxplore study calibrate", tmp_path / "scratch")
    assert not same
    assert line.startswith("study: the same, byte for byte") and "rewrote x.settings.json" in line
    assert settings.read_text() == '{"recovery": "committed"}'


def test_a_wall_time_line_is_left_out_of_the_comparison_and_said(tmp_path, monkeypatch):
    tool = _tool()
    _, writes = _faked(tool, monkeypatch, tmp_path, "kidnap", "| a |\n\nWall time of each agent's study: 1.0 min.\n")
    writes("| a |\n\nWall time: 2.0 min.\n")
    same, line = tool.check("kidnap", "stratxplore study kidnap", tmp_path / "one")
    assert same and "but for its wall-time line" in line
    writes("| b |\n\nWall time: 2.0 min.\n")
    same, line = tool.check("kidnap", "stratxplore study kidnap", tmp_path / "two")
    assert not same and line.endswith("first change: -| a |")


def test_a_table_a_pipeline_writes_is_named_not_rerun(tmp_path, monkeypatch, capsys):
    tool = _tool()
    results, writes = _faked(tool, monkeypatch, tmp_path, "default_switch", "| a |\n")
    (results / "index.yaml").write_text('default_switch: {title: x, status: current, '
                                        'command: "stratxplore pipeline pipelines/default.yaml"}\n')
    writes("| b |\n", then=lambda: pytest.fail("a pipeline was rerun"))
    assert tool.main(["--all"]) == 0
    assert capsys.readouterr().out.startswith("default_switch: not checked: a pipeline writes it")
