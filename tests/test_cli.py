import json
from pathlib import Path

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
    # No prediction at all is an error, not a table of NaN (which --json would print as non-JSON).
    pred.write_text(json.dumps([]))
    for extra in ([], ["--json"]):
        assert main(["evaluate", "--split", "val_seen", str(pred), *extra]) == 1
        captured = capsys.readouterr()
        assert "pred.json: no prediction to score" in captured.err and "NaN" not in captured.out
    assert main(["run", "--agent", "shortest", "--split", "val_seen", "--out", str(pred), "--quiet"]) == 0
    pred.write_text(json.dumps(json.loads(pred.read_text())[:1]))
    capsys.readouterr()
    assert main(["evaluate", "--split", "val_seen", str(pred)]) == 0
    assert "1020 of 1021 episodes have no prediction" in capsys.readouterr().err
    assert main(["evaluate", "--split", "val_seen", str(pred), "--require-all"]) == 1
    assert "episodes have no prediction" in capsys.readouterr().err
    pred.write_text(json.dumps([{"instr_id": "nope_0", "trajectory": [["x", 0, 0]]}]))
    assert main(["evaluate", "--split", "val_seen", str(pred)]) == 1
    assert "record 0 (instr_id nope_0): unknown instr_id" in capsys.readouterr().err


@pytest.mark.slow
def test_data_check_command(capsys):
    assert main(["data", "check", "--quiet"]) == 0
    assert "all files match" in capsys.readouterr().out


def test_data_encode(tmp_path, capsys):
    out = tmp_path / "R2R_val_seen_enc.json"
    assert main(["data", "encode", "--split", "val_seen", "--out", str(out), "--max-length", "80"]) == 0
    records = json.loads(out.read_text())
    assert len(records) == 340 and all(len(e) <= 80 and e[0] == 101 for r in records for e in r["instr_encodings"])
    assert "wrote 1021 encoded instructions" in capsys.readouterr().out


def test_features_objects_report(capsys):
    assert main(["features", "objects", "--scans", "17DRP5sb8fy"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["scans"] == 1 and report["placed"] == 100 and report["residual_median_m"] < 0.05


@pytest.mark.slow
def test_features_build_and_bev_png(tmp_path, capsys):
    from stratxplore.features.store import FeatureStore

    out = tmp_path / "views_glove.h5"
    assert main(["features", "build", "--embedding", "glove", "--out", str(out), "--quiet"]) == 0
    stats = json.loads(capsys.readouterr().out)
    assert stats["viewpoints"] == stats["written"] == 10567 and stats["dim"] == 51
    store = FeatureStore(out)
    assert len(store) == 10567 and store.shape == (36, 51)
    png = tmp_path / "bev.png"
    assert main(["features", "bev", "--scan", "17DRP5sb8fy", "--viewpoint", "10c252c90fa24ef3b698c6f54d984c5c",
                 "--heading", "4.71", "--embedding", "glove", "--png", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_run_heuristic_with_recovery_and_the_study(tmp_path, capsys):
    out = tmp_path / "pred.json"
    assert main(["run", "--agent", "heuristic", "--recovery", "--embedding", "glove", "--split", "val_seen",
                 "--out", str(out), "--max-steps", "15", "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "wrote 1021 trajectories" in printed and "recovery: the switch fired" in printed
    assert main(["evaluate", "--split", "val_seen", str(out), "--json", "--require-all"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1021
    study = tmp_path / "study"
    assert main(["study", "recovery", "--splits", "val_seen", "--embedding", "glove", "--out", str(study),
                 "--quiet"]) == 0
    results = json.loads((study / "result.json").read_text())["results"]["val_seen"]
    assert set(results) == {"without_recovery", "with_recovery", "switch"}
    assert "| val_seen | yes |" in (study / "table.md").read_text()


@pytest.mark.slow
def test_the_recovery_study_runs_with_the_switch_flags_given(tmp_path, monkeypatch):
    """`study recovery --switch confidence_threshold=...` (once its own flags) once ran the paper's switch whatever
    the flags said."""
    from stratxplore.experiments import recovery_study

    seen = []
    monkeypatch.setattr(recovery_study, "recovery_study", lambda *args, **kw: seen.append(args[4]) or {})
    monkeypatch.setattr(recovery_study, "study_markdown", lambda results: "")
    assert main(["study", "recovery", "--splits", "val_seen", "--embedding", "glove", "--switch",
                 "confidence_threshold=0.3", "switch_candidates=unvisited", "--out", str(tmp_path / "study"),
                 "--quiet"]) == 0
    assert seen[0].confidence_threshold == 0.3 and seen[0].switch_candidates == "unvisited"


@pytest.mark.slow
def test_compare_is_the_quick_start_job(tmp_path, capsys):
    table = tmp_path / "table.json"
    assert main(["compare", "--split", "val_seen", "--embedding", "glove", "--quiet", "--json", str(table)]) == 0
    out = capsys.readouterr().out
    for name in ("random", "shortest", "heuristic", "heuristic+recovery"):
        assert f"| {name} |" in out
    rows = json.loads(table.read_text())
    assert rows["shortest"]["sr"] == 100 and rows["random"]["episodes"] == 1021


@pytest.mark.slow
def test_train_run_and_resume_commands(tmp_path, capsys):
    out = tmp_path / "run"
    tiny = str(Path(__file__).resolve().parents[1] / "configs" / "tiny.yaml")
    base = ["--config", tiny, "--out", str(out), "--quiet"]
    assert main(["train", *base, "--set", "train_episodes=8"]) == 0
    history = json.loads(capsys.readouterr().out)["history"]
    assert len(history) == 1 and "val_unseen_sr" in history[0]
    assert (out / "best.weights.pt").is_file() and (out / "config.yaml").is_file()
    # Resuming a finished run continues it (nothing left to do); another learning rate, or another number of
    # epochs (the schedules were fixed when the run started), is refused.
    assert main(["train", *base, "--set", "train_episodes=8", "--resume"]) == 0
    assert json.loads(capsys.readouterr().out)["epochs"] == 1
    for change in ("optim.lr=0.5", "optim.epochs=2"):
        assert main(["train", *base, "--set", "train_episodes=8", change, "--resume"]) == 1
        assert f"another configuration: {change.split('=')[0]}" in capsys.readouterr().err
    pred = tmp_path / "pred.json"
    for agent in ("neural", "stratxplore"):
        assert main(["run", "--agent", agent, "--checkpoint", str(out / "best.weights.pt"), "--split", "val_seen",
                     "--out", str(pred), "--max-steps", "5", "--quiet"]) == 0
        printed = capsys.readouterr().out
        assert "wrote 1021 trajectories" in printed and "planner: opening prior 0.0\n" in printed
    # a BETA saved beside the checkpoint is run and said; an explicit one wins
    from stratxplore.agents.neural import save_policy_settings

    save_policy_settings(out / "best.weights.pt", 0.7)
    run = ["run", "--agent", "neural", "--checkpoint", str(out / "best.weights.pt"), "--split", "val_seen",
           "--episodes", "4", "--out", str(pred), "--quiet"]
    assert main(run) == 0
    assert f"planner: opening prior 0.7 (saved in {out / 'best.settings.json'})" in capsys.readouterr().out
    assert main([*run, "--planner", "opening_prior=0"]) == 0
    assert "planner: opening prior 0.0\n" in capsys.readouterr().out
    assert main(["run", "--agent", "neural", "--split", "val_seen", "--out", str(pred)]) == 1
    assert "need a checkpoint (--checkpoint)" in capsys.readouterr().err
    assert main(["pretrain", "--config", tiny, "--out", str(tmp_path / "pt"), "--quiet",
                 "--set", "pretrain.steps=4", "pretrain.tasks={sap: 1.0, dp: 1.0}"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 4


@pytest.mark.parametrize("dataset", ["r2r", "r4r"])
def test_the_paper_table_studies(tmp_path, capsys, dataset):
    out = tmp_path / dataset
    assert main(["study", dataset, "--agents", "random", "shortest", "--episodes", "5", "--embedding", "glove",
                 "--out", str(out), "--quiet"]) == 0
    table = (out / "table.md").read_text()
    saved = json.loads((out / "result.json").read_text())
    results = saved["results"]
    assert set(results) == {"val_seen", "val_unseen"} and saved["max_steps"] == (15 if dataset == "r2r" else 30)
    assert results["val_seen"]["shortest"]["sr"] == 100 and results["val_unseen"]["random"]["episodes"] == 5
    sizes = {"r2r": 1021, "r4r": 1035}[dataset]
    assert f"{dataset.upper()} val_seen: a fixed random sample of 5 of its {sizes} episodes" in table
    head = {"r2r": "| agent | TL | NE | SR | OSR | SPL | nDTW | episodes |",
            "r4r": "| agent | NE | TL | SR | CLS | nDTW | SDTW | episodes |"}[dataset]
    assert head in table
    # R2R val_unseen carries the paper's SR / SPL (Table III's baselines); R4R has no paper figure recorded here.
    assert ("| StratXplore (paper) |  |  | 76 |  | 65 |  | |" in table) == (dataset == "r2r")


def test_the_step_limit_is_the_tasks_unless_given():
    from stratxplore.cli.main import build_parser, parse

    def limit(*argv):
        args = parse(build_parser(), list(argv))
        return args.built.agents.max_steps if hasattr(args, "built") else args.max_steps

    for command in (["run", "--agent", "random", "--split", "val_seen", "--out", "p.json"], ["compare"],
                    ["study", "recovery"], ["study", "calibrate"]):
        assert limit(*command) == 15 and limit(*command, "--dataset", "r4r") == 30
        assert limit(*command, "--dataset", "r4r", "--max-steps", "7") == 7
    assert limit("study", "r4r") == 30 and limit("study", "kidnap") == 15
