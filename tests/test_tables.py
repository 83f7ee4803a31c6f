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
