"""The pipeline file: checked whole before any stage runs, run stage by stage, resumed, published."""

import json
from pathlib import Path

import pytest
import yaml

from stratxplore.agents.recovery_agent import save_recovery_settings
from stratxplore.cli.main import main
from stratxplore.data.errors import DataError
from stratxplore.data.io import read_beside, read_settings, settings_path
from stratxplore.experiments.pipeline import StudyStage, TrainStage, load_pipeline, publish_checkpoint, run_pipeline
from stratxplore.model.weights import read_state, trained_without_heldout
from stratxplore.recovery import RecoveryConfig

ROOT = Path(__file__).resolve().parents[1]
TINY_RUN = {"train_episodes": 8, "validation.episodes": 2}


def _write(tmp_path, pipeline: dict) -> Path:
    path = tmp_path / "pipeline.yaml"
    path.write_text(yaml.safe_dump(pipeline, sort_keys=False))
    return path


def _tiny(tmp_path, **changes) -> dict:
    pipeline = {"version": 1, "checkpoint": str(tmp_path / "ckpt" / "tiny.weights.pt"), "stages": [
        {"name": "first", "train": "configs/tiny.yaml", "set": TINY_RUN},
        {"name": "second", "train": "configs/tiny.yaml", "init": "first", "set": {**TINY_RUN, "optim.lr": 0.0005}},
        {"name": "prior", "study": "prior", "planner": "second", "options": {"betas": [0, 1], "episodes": 2},
         "table": str(tmp_path / "prior_table")},
    ], "publish": "second", "table": str(tmp_path / "table")}
    return {**pipeline, **changes}


@pytest.fixture(autouse=True)
def _in_repo(monkeypatch):
    monkeypatch.chdir(ROOT)  # the config paths of a pipeline are read from the current folder


def test_the_committed_pipelines_are_valid(tmp_path):
    files = sorted((ROOT / "pipelines").glob("*.yaml"))
    assert files
    for path in files:
        pipeline = load_pipeline(path, tmp_path)
        assert any(isinstance(s, TrainStage) for s in pipeline.stages)
        assert all(s.config.train_split == "train" for s in pipeline.stages if isinstance(s, TrainStage))
        assert pipeline.publish is not None or pipeline.table is not None


@pytest.mark.parametrize("change, words", [
    ({"version": 2}, "version: this stratxplore reads pipeline version 1"),
    ({"stagez": []}, "unknown key 'stagez'"),
    ({"publish": "prior"}, "publish: names no training stage: 'prior'"),
    ({"checkpoint": "x.pt"}, "checkpoint: must end in .weights.pt"),
    ({"checkpoint": None, "publish": None, "table": None}, "publishes a checkpoint .* writes a table"),
])
def test_a_wrong_top_level_is_an_error_naming_the_key(tmp_path, change, words):
    pipeline = {k: v for k, v in _tiny(tmp_path, **change).items() if v is not None}
    with pytest.raises(DataError, match=words):
        load_pipeline(_write(tmp_path, pipeline), tmp_path / "out")


BAD_STAGES = [
    (1, {"init": "third"}, "stage 'second': init names no earlier training stage: 'third' (earlier: first)"),
    (0, {"init": "second"}, "stage 'first': init names no earlier training stage: 'second'"),
    (0, {"colour": "blue"}, "stage 'first': unknown key 'colour'"),
    (0, {"set": {"epochz": 2}}, "stage 'first': --set: epochz=2: unknown config field 'epochz'"),
    (0, {"train": "configs/missing.yaml"}, "stage 'first': configs/missing.yaml: cannot read the configuration"),
    (2, {"planner": "nowhere"}, "stage 'prior': planner names no earlier training stage: 'nowhere'"),
    (2, {"options": {"betaz": [1]}}, "stage 'prior' options: unknown key 'betaz'"),
    (2, {"options": {"betas": [-1]}}, "stage 'prior' options: betas must each be >= 0"),
    (2, {"options": {"selection": "val_unseen"}}, "stage 'prior' options: selection must be one of"),
    (2, {"study": "nothing"}, "stage 'prior': unknown study 'nothing'"),
    (2, {"table": ["results"]}, "stage 'prior': table is the folder its table is copied to"),
    (1, {"name": "first"}, "stage 'first': two stages have this name"),
]


@pytest.mark.parametrize("index, change, words", BAD_STAGES)
def test_a_wrong_stage_is_an_error_naming_the_stage(tmp_path, index, change, words):
    pipeline = _tiny(tmp_path)
    pipeline["stages"][index] = {**pipeline["stages"][index], **change}
    with pytest.raises(DataError) as err:
        load_pipeline(_write(tmp_path, pipeline), tmp_path / "out")
    assert words in str(err.value) and str(tmp_path / "pipeline.yaml") in str(err.value)


def test_the_cli_checks_the_file_before_any_stage_runs(tmp_path, capsys):
    pipeline = _tiny(tmp_path)
    pipeline["stages"][2]["options"] = {"betas": [-1]}
    out = tmp_path / "out"
    assert main(["pipeline", str(_write(tmp_path, pipeline)), "--out", str(out), "--quiet"]) == 1
    assert "betas must each be >= 0" in capsys.readouterr().err and not (out / "first").exists()


@pytest.mark.parametrize("args, words", [
    (["--only", "nowhere"], "--only names no stage: 'nowhere'"),
    (["--only", "first", "--until", "first"], "--only and --until are two ways"),
    (["--only", "prior"], "stage 'prior': the planner it studies is missing (stage 'second' has not run)"),
])
def test_only_names_stages_whose_inputs_have_run(tmp_path, capsys, args, words):
    out = tmp_path / "out"
    assert main(["pipeline", str(_write(tmp_path, _tiny(tmp_path))), "--out", str(out), "--quiet", *args]) == 1
    err = capsys.readouterr().err
    assert words in err and len(err.strip().splitlines()) == 1
    assert not (out / "first").exists() and not (out / "prior").exists()


@pytest.mark.slow
def test_only_runs_some_stages_and_publishes_once_their_sources_have_run(tmp_path, source):
    path, out = _write(tmp_path, _tiny(tmp_path)), tmp_path / "out"
    pipeline, said = load_pipeline(path, out), []
    record = run_pipeline(pipeline, out, source, progress=False, only=["first"], say=said.append)
    assert list(record) == ["first"] and not (tmp_path / "table").exists() and not (tmp_path / "ckpt").exists()
    assert f"table {tmp_path / 'table'} not written: stage(s) second have not run" in said
    assert f"{tmp_path / 'ckpt' / 'tiny.weights.pt'} not published: stage(s) second, prior have not run" in said
    record = run_pipeline(pipeline, out, source, progress=False, only=["second"], say=said.append)
    assert list(record) == ["first", "second"] and (tmp_path / "table" / "table.md").is_file()
    assert not (tmp_path / "ckpt").exists()  # the study that chooses its settings has not run
    said.clear()
    record = run_pipeline(pipeline, out, source, progress=False, only=["prior"], say=said.append)
    assert said[0] == "stage prior: running" and list(record) == ["first", "second", "prior"]
    assert read_state(tmp_path / "ckpt" / "tiny.weights.pt")["metrics"] == read_state(out / "second" /
                                                                                       "best.weights.pt")["metrics"]


@pytest.mark.slow
def test_a_pipeline_runs_resumes_and_publishes(tmp_path, source):
    path, out = _write(tmp_path, _tiny(tmp_path)), tmp_path / "out"
    said = []
    pipeline = load_pipeline(path, out)
    assert isinstance(pipeline.stages[2], StudyStage)
    first = run_pipeline(pipeline, out, source, progress=False, until="first", say=said.append)
    assert list(first) == ["first"] and not (tmp_path / "ckpt").exists()  # stopped there: nothing published
    record = run_pipeline(pipeline, out, source, progress=False, say=said.append)
    assert said[:2] == ["stage first: running", f"stage first: done ({first['first']['seconds']} s), kept"]
    assert "stage second: running" in said and "stage prior: running" in said
    assert list(record) == ["first", "second", "prior"]
    published = tmp_path / "ckpt" / "tiny.weights.pt"
    state = read_state(published)
    assert trained_without_heldout(state) and state["metrics"]
    assert yaml.safe_load((tmp_path / "ckpt" / "tiny.yaml").read_text())["optim"]["lr"] == 0.0005
    assert json.loads((out / "prior" / "result.json").read_text())["chosen_on"] == "heldout"
    for name in ("table.md", "result.json"):  # the study stage's table, copied to its results folder
        assert (tmp_path / "prior_table" / name).read_bytes() == (out / "prior" / name).read_bytes()
    (tmp_path / "prior_table" / "table.md").unlink()  # ... and written again by a run with every stage done
    # The prior study looked at a sample (episodes: 2), so it chose nothing to save: no settings are published.
    assert sorted(p.name for p in published.parent.iterdir()) == ["tiny.weights.pt", "tiny.yaml"]
    # The table of the training stages: each at its kept epoch, and the one the selection split prefers.
    table = json.loads((tmp_path / "table" / "result.json").read_text())
    assert [r["stage"] for r in table["rows"]] == ["first", "second"] and table["rows"][1]["start"] == "first"
    best = max(table["rows"], key=lambda r: r["heldout_sr"] + r["heldout_spl"])
    assert table["chosen"] == {"heldout": best["stage"]} and all(r["minutes"] >= 0 for r in table["rows"])
    assert f"Chosen on heldout: **{best['stage']}**" in (tmp_path / "table" / "table.md").read_text()
    # A second run keeps every finished stage; a changed stage is refused, not silently kept.
    said.clear()
    run_pipeline(pipeline, out, source, progress=False, say=said.append)
    assert all(line.endswith("kept") for line in said[:3])
    assert (tmp_path / "prior_table" / "table.md").read_bytes() == (out / "prior" / "table.md").read_bytes()
    changed = _tiny(tmp_path)
    changed["stages"][1]["set"] = {**TINY_RUN, "optim.lr": 0.0009}
    with pytest.raises(DataError, match="stage 'second': finished with other settings than the file's \\(optim.lr"):
        run_pipeline(load_pipeline(_write(tmp_path, changed), out), out, source, progress=False, say=said.append)


def test_publishing_copies_the_settings_and_drops_stale_ones(tmp_path):
    stage, ckpt = tmp_path / "stage", tmp_path / "ckpt" / "default.weights.pt"
    stage.mkdir()
    (stage / "best.weights.pt").write_bytes(b"PK weights")
    (stage / "config.yaml").write_text("lr: 0.1\n")
    save_recovery_settings(stage / "best.weights.pt", RecoveryConfig(switch="learned"), chosen_on="heldout")
    ckpt.parent.mkdir()
    (ckpt.parent / "default.policy.json").write_text('{"policy": {"opening_prior": 2.0}}')  # an old choice, old layout
    written = publish_checkpoint(stage, ckpt)
    assert sorted(p.name for p in written) == ["default.settings.json", "default.weights.pt", "default.yaml"]
    assert ckpt.read_bytes() == b"PK weights" and not (ckpt.parent / "default.policy.json").exists()
    assert read_settings(ckpt) == read_settings(stage / "best.weights.pt")
    assert read_beside(ckpt, "recovery")["switch"] == "learned" and read_beside(ckpt, "policy") == {}
    # A stage whose studies chose nothing leaves the checkpoint no settings: none from before are read with it.
    (stage / "best.settings.json").unlink()
    publish_checkpoint(stage, ckpt)
    assert read_settings(ckpt) == {} and not settings_path(ckpt).exists()


def test_a_study_stage_takes_switch_settings_checked_as_the_command_line_does(tmp_path):
    pipeline = _tiny(tmp_path)
    pipeline["stages"][2] = {"name": "calibrate", "study": "calibrate", "planner": "second",
                             "switch": {"switch_candidates": "unvisited", "confidence_threshold": 0}}
    stage = load_pipeline(_write(tmp_path, pipeline), tmp_path / "out").stages[2]
    assert dict(stage.study.agents.switch) == {"switch_candidates": "unvisited", "confidence_threshold": 0.0}
    pipeline["stages"][2]["switch"] = {"confidence_threshold": 2}
    with pytest.raises(DataError, match="stage 'calibrate' switch: confidence_threshold must be in"):
        load_pipeline(_write(tmp_path, pipeline), tmp_path / "out")


@pytest.mark.slow
def test_the_opening_prior_is_chosen_on_the_selection_split_by_first_step_accuracy(source, graphs):
    import random

    from stratxplore.agents.neural import NeuralPolicy
    from stratxplore.env.tasks import load_task
    from stratxplore.experiments.opening_prior_study import choose_opening_prior, first_step_accuracy

    policy = NeuralPolicy.from_checkpoint(ROOT / "results/checkpoints/default.weights.pt", source, graphs)
    before = policy.opening_prior
    seen = random.Random(0).sample(load_task("r2r", "val_seen", source, graphs), 60)
    unseen = random.Random(0).sample(load_task("r2r", "val_unseen", source, graphs), 60)
    result = choose_opening_prior(policy, seen, unseen, graphs, (0.0, 1.5, 6.0), "val_seen", progress=False)
    by_beta = {row["beta"]: row["val_seen"] for row in result["grid"]}
    assert result["chosen"] == min(b for b, a in by_beta.items() if a == max(by_beta.values()))
    assert len(set(by_beta.values())) > 1  # the prior changes first decisions
    assert policy.opening_prior == before  # each BETA is tried on a policy left as it was
    assert by_beta[1.5] == first_step_accuracy(policy, seen, graphs, 1.5, progress=False)


def test_a_pretraining_stage_starts_the_next_and_is_neither_published_nor_studied(tmp_path):
    pipeline = _tiny(tmp_path)
    pipeline["stages"][0] = {"name": "first", "train": "configs/tiny.yaml", "pretrain": True,
                             "set": {"pretrain.steps": 2, "train_episodes": 8}}
    loaded = load_pipeline(_write(tmp_path, pipeline), tmp_path / "out")
    assert loaded.stages[0].pretrain and loaded.stages[1].init == "first"
    with pytest.raises(DataError, match="publish: names no training stage: 'first'"):
        load_pipeline(_write(tmp_path, {**pipeline, "publish": "first"}), tmp_path / "out")
    pipeline["stages"][2]["planner"] = "first"
    with pytest.raises(DataError, match="planner names no earlier training stage: 'first'"):
        load_pipeline(_write(tmp_path, pipeline), tmp_path / "out")


@pytest.mark.slow
def test_a_pretraining_stage_runs_and_its_last_weights_start_the_next(tmp_path, source):
    pipeline = _tiny(tmp_path, publish=None, checkpoint=None)
    pipeline = {k: v for k, v in pipeline.items() if v is not None}
    pipeline["stages"] = [{"name": "pt", "train": "configs/tiny.yaml", "pretrain": True,
                           "set": {"pretrain.steps": 2, "train_episodes": 8, "pretrain.tasks": {"mlm": 1.0}}},
                          {"name": "ft", "train": "configs/tiny.yaml", "init": "pt", "set": TINY_RUN}]
    out = tmp_path / "out"
    record = run_pipeline(load_pipeline(_write(tmp_path, pipeline), out), out, source, progress=False,
                          say=lambda line: None)
    assert list(record) == ["pt", "ft"] and (out / "pt" / "last.pt").is_file()
    rows = json.loads((tmp_path / "table" / "result.json").read_text())["rows"]
    assert [r["stage"] for r in rows] == ["ft"] and rows[0]["start"] == "pt"
