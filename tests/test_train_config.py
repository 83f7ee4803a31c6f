"""The training configuration's groups, and the flat layout that earlier files and ``--set`` wrote."""

import dataclasses
from pathlib import Path

import pytest
import yaml

from stratxplore.data.errors import DataError
from stratxplore.train.config import (
    FLAT,
    GROUPS,
    AugmentConfig,
    TrainConfig,
    config_differences,
    dump_config,
    from_dict,
    load_config,
    replaced,
    to_dict,
    with_overrides,
)

ROOT = Path(__file__).resolve().parents[1]


def _flattened(config: TrainConfig) -> dict:
    """``config`` written in the flat layout, as files were before the groups."""
    raw = to_dict(config)
    for old, new in FLAT.items():
        group, name = new.split(".")
        raw[old] = raw[group].pop(name)
    return {k: v for k, v in raw.items() if not (k in GROUPS and v == {})}


def test_every_field_of_every_group_has_exactly_one_flat_name():
    grouped = {f"{g}.{f.name}" for g, cls in GROUPS.items() for f in dataclasses.fields(cls)}
    assert sorted(FLAT.values()) == sorted(grouped)


@pytest.mark.parametrize("name", ["default", "tiny", "r4r", "duet_size"])
def test_a_config_in_the_flat_layout_reads_as_the_grouped_one(name):
    config = load_config(ROOT / "configs" / f"{name}.yaml")
    assert from_dict(_flattened(config)) == config
    assert load_config_text(dump_config(config)) == config  # a dumped config reads back whole


def load_config_text(text: str) -> TrainConfig:
    return from_dict(yaml.safe_load(text))


def test_saved_configs_load_flat_or_grouped():
    # Runs saved before the groups wrote the flat layout (as the R4R checkpoint of commit bd17ee7 did); the
    # committed checkpoints' configs are grouped
    flat = {"model": {"hidden": 256, "max_steps": 20}, "lr": 0.0001, "recipe": "duet", "loss_lambda": 0.4,
            "max_steps": 30, "val_splits": ["val_seen"], "dataset": "r4r", "train_episodes": 3200}
    config = from_dict(flat, saved=True)
    assert config.optim.lr == flat["lr"] and config.rollout.max_steps == 30 and config.dataset == "r4r"
    assert config.rollout.recipe == flat["recipe"] and config.loss.action_weight == flat["loss_lambda"]
    assert config.validation.splits == ("val_seen",) and config.train_episodes == 3200
    for name in ("default", "r4r"):
        saved = yaml.safe_load((ROOT / "results" / "checkpoints" / f"{name}.yaml").read_text())
        config = from_dict(saved, saved=True)
        assert config.optim.lr == saved["optim"]["lr"] and config.rollout.recipe == saved["rollout"]["recipe"]
        assert config.model.text_adapter_layers == saved["model"]["text_adapter_layers"] == 1


def test_a_flat_set_key_names_its_grouped_field():
    base = load_config(ROOT / "configs" / "tiny.yaml")
    for flat, grouped in [("lr=0.25", "optim.lr=0.25"), ("val_splits=[val_seen]", "validation.splits=[val_seen]"),
                          ("augment=paths.json", "augment.paths=paths.json"),
                          ("loss_lambda=1", "loss.action_weight=1")]:
        assert with_overrides(base, [flat]) == with_overrides(base, [grouped])
    assert replaced(base, lr=0.25, max_steps=3) == replaced(base, optim__lr=0.25, rollout__max_steps=3)
    assert replaced(base, augment="p.json").augment.paths == "p.json"  # the flat name of augment.paths
    assert replaced(base, augment=AugmentConfig(mirror_prob=0.5)).augment == AugmentConfig(mirror_prob=0.5)


def test_both_layouts_of_one_field_is_an_error_naming_it():
    with pytest.raises(DataError, match="lr is the flat layout's name of optim.lr"):
        from_dict({"lr": 0.1, "optim": {"lr": 0.2}})
    with pytest.raises(DataError, match="optim is a group of fields"):
        from_dict({"optim": 3})
    with pytest.raises(DataError, match="unknown config field 'optim.lrr'"):
        with_overrides(TrainConfig(), ["optim.lrr=1"])


def test_each_group_checks_its_own_ranges_with_its_name():
    with pytest.raises(ValueError, match=r"optim.lr_min must be in \[0, 1\]"):
        replaced(TrainConfig(), lr_min=2.0)
    with pytest.raises(ValueError, match="pretrain.tasks must be weights >= 0"):
        replaced(TrainConfig(), pretrain_tasks={"mlm": 0.0})
    with pytest.raises(ValueError, match="runtime.device must be cpu, cuda or cuda:N"):
        replaced(TrainConfig(), device="tpu")


def test_a_resumed_run_may_change_how_it_runs_but_not_what_it_learns():
    base = TrainConfig()
    assert config_differences(base, replaced(base, threads=1, val_episodes=5, log_every=3)) == []
    assert config_differences(base, replaced(base, lr=1e-3)) == [
        "optim.lr: checkpoint has 0.0002, asked for 0.001"]
    assert config_differences(base, replaced(base, pretrain_tasks={"mlm": 1.0})) == [
        "pretrain.tasks: checkpoint has {'mlm': 1.0, 'sap': 1.0, 'mrc': 1.0, 'dp': 1.0}, asked for {'mlm': 1.0}"]
