"""The selection split: a fixed tenth of train's houses, in no training set (DESIGN section 9)."""


from dataclasses import replace

import pytest
import torch

from conftest import TINY
from stratxplore.data.errors import DataError
from stratxplore.data.heldout import HELDOUT_SCANS, draw_heldout_scans
from stratxplore.data.r2r import load_r2r, load_released, load_reverie, r2r_file
from stratxplore.env.tasks import load_task
from stratxplore.train.config import TrainConfig, ValidationConfig, replaced, selection_split
from stratxplore.train.pretrain import Pretrainer


def test_the_listed_houses_are_the_seeded_draw(source):
    train, seen = load_released(source, r2r_file("train")), load_released(source, r2r_file("val_seen"))
    assert draw_heldout_scans(train, seen) == HELDOUT_SCANS
    assert draw_heldout_scans(train, seen, fraction=0.2) > HELDOUT_SCANS  # a larger share extends the same order


def test_the_split_is_about_a_tenth_of_train_and_partitions_it(source):
    released = load_released(source, r2r_file("train"))
    train, heldout = load_r2r(source, "train"), load_r2r(source, "heldout")
    instructions = sum(len(p.instructions) for p in released)
    assert sum(len(p.instructions) for p in heldout) == 1416 and instructions == 14039  # 10.1%, as documented
    assert {p.scan for p in heldout} == HELDOUT_SCANS
    assert sorted(p.path_id for p in train + heldout) == sorted(p.path_id for p in released)
    # the houses val_seen shares with it are few: 33 of its 1,021 episodes
    assert sum(len(p.instructions) for p in load_r2r(source, "val_seen") if p.scan in HELDOUT_SCANS) == 33


def test_no_training_set_holds_a_heldout_house(source, graphs):
    # (the heuristic's five calibration weights are the one fit that reads them: AgentFactory.heuristic_config)
    assert not {p.scan for p in load_r2r(source, "train")} & HELDOUT_SCANS
    assert not {ep.scan for ep in load_task("r4r", "train", source, graphs)} & HELDOUT_SCANS
    assert not {r.episode.scan for r in load_reverie(source, "train")} & HELDOUT_SCANS
    r4r_heldout = load_task("r4r", "heldout", source, graphs)
    assert r4r_heldout and {ep.scan for ep in r4r_heldout} <= HELDOUT_SCANS  # one house has no joins


@pytest.mark.parametrize("dataset", ["r2r", "r4r"])
def test_training_and_pretraining_read_no_heldout_house(tmp_path, source, dataset):
    config = replaced(TINY, dataset=dataset, train_episodes=None, pretrain_tasks={"og": 1.0, "mlm": 1.0},
                     model=replace(TINY.model, og_dim=50))
    trainer = Pretrainer(config, tmp_path / "run", source, progress=False)
    assert not {ep.scan for ep in trainer.episodes} & HELDOUT_SCANS
    trainer._og(trainer.episodes[:1])  # builds the REVERIE source
    assert trainer._reverie and not {r.episode.scan for r in trainer._reverie} & HELDOUT_SCANS


def test_the_selection_split_is_chosen_on_and_never_trained_on():
    only_seen = TrainConfig(validation=ValidationConfig(splits=("val_seen",)))
    assert selection_split(TrainConfig()) == "heldout" and selection_split(only_seen) == "val_seen"
    with pytest.raises(ValueError, match="train_split must be one of train"):
        TrainConfig(train_split="heldout")


def test_an_unknown_split_names_the_known_ones(source):
    with pytest.raises(DataError, match="heldout"):
        load_r2r(source, "held_out")


def test_weights_record_the_houses_they_never_trained_on(tmp_path, source):
    """A run from scratch holds the selection split's houses out, and its weights say so; a run started from
    weights that saw them (as weights from before the split) does not, so choosing on them is
    refused; the committed checkpoints, which the pipelines trained without them, say so."""
    from stratxplore.cli.main import main
    from stratxplore.model.weights import read_state, trained_without_heldout

    assert trained_without_heldout(read_state("results/checkpoints/default.weights.pt"))
    assert trained_without_heldout(read_state("results/checkpoints/r4r.weights.pt"))
    tiny = "configs/tiny.yaml"
    fresh, started = tmp_path / "fresh", tmp_path / "started"
    assert main(["train", "--config", tiny, "--out", str(fresh), "--set", "train_episodes=4", "validation.episodes=2",
                 "--quiet"]) == 0
    assert trained_without_heldout(read_state(fresh / "best.weights.pt"))
    assert main(["train", "--config", tiny, "--out", str(started), "--init", str(fresh / "best.weights.pt"),
                 "--set", "train_episodes=4", "validation.episodes=2", "--quiet"]) == 0
    assert trained_without_heldout(read_state(started / "best.weights.pt"))
    exposed = read_state(fresh / "best.weights.pt")
    exposed["held_out"] = []  # as weights trained before the split
    torch.save(exposed, tmp_path / "exposed.pt")
    assert main(["train", "--config", tiny, "--out", str(tmp_path / "late"), "--init", str(tmp_path / "exposed.pt"),
                 "--set", "train_episodes=4", "validation.episodes=2", "--quiet"]) == 0
    assert not trained_without_heldout(read_state(tmp_path / "late" / "best.weights.pt"))


def test_choosing_on_heldout_for_weights_that_saw_its_houses_is_a_one_line_error(tmp_path, capsys):
    from stratxplore.cli.main import main
    from stratxplore.model.weights import read_state

    exposed = read_state("results/checkpoints/r4r.weights.pt")
    exposed["held_out"] = []  # as the R4R checkpoint of before the split (commit bd17ee7)
    torch.save(exposed, tmp_path / "exposed.weights.pt")
    assert main(["study", "calibrate", "--dataset", "r4r", "--checkpoint", str(tmp_path / "exposed.weights.pt"),
                 "--first", "2", "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "trained on the held-out houses" in err and "--selection val_seen" in err and "Traceback" not in err
