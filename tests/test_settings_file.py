"""One settings file beside a checkpoint: a section per choice, each with how it was chosen."""

import json

import pytest

from stratxplore.agents.neural import load_policy_settings, save_policy_settings
from stratxplore.agents.recovery_agent import load_recovery_settings, save_recovery_settings
from stratxplore.data.errors import DataError
from stratxplore.data.io import (
    legacy_settings_path,
    read_beside,
    read_provenance,
    read_settings,
    settings_path,
    write_beside,
)
from stratxplore.recovery import RecoveryConfig


def test_each_choice_is_a_section_of_one_file_and_saving_one_keeps_the_others(tmp_path):
    checkpoint = tmp_path / "run.weights.pt"
    save_policy_settings(checkpoint, 1.5, chosen_on="heldout", by="first-step accuracy")
    save_recovery_settings(checkpoint, RecoveryConfig(confidence_threshold=0.2), chosen_on="heldout")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.settings.json"]  # no lock or temporary file left
    payload = json.loads(settings_path(checkpoint).read_text())
    assert list(payload) == ["policy", "recovery"]
    assert payload["policy"] == {"settings": {"opening_prior": 1.5}, "chosen_on": "heldout",
                                 "by": "first-step accuracy"}
    assert load_policy_settings(checkpoint) == {"opening_prior": 1.5}
    assert load_recovery_settings(checkpoint)["confidence_threshold"] == 0.2
    save_policy_settings(checkpoint, 0.5, chosen_on="val_seen")  # a new choice replaces its own section only
    assert read_provenance(checkpoint, "policy") == {"chosen_on": "val_seen"}
    assert read_provenance(checkpoint, "recovery") == {"chosen_on": "heldout"}


def test_a_checkpoint_with_a_file_per_section_reads_and_is_merged_at_the_next_save(tmp_path):
    checkpoint = tmp_path / "old.weights.pt"
    legacy_settings_path(checkpoint, "policy").write_text(json.dumps(
        {"policy": {"opening_prior": 1.5}, "chosen_on": "val_seen"}))
    legacy_settings_path(checkpoint, "recovery").write_text(json.dumps(
        {"recovery": {"confidence_threshold": 0.0}, "chosen_on": "val_seen"}))
    assert read_beside(checkpoint, "policy") == {"opening_prior": 1.5}
    assert read_provenance(checkpoint, "recovery") == {"chosen_on": "val_seen"}
    write_beside(checkpoint, "switch", {"kind": "linear"}, fit_on="forks")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old.settings.json"]
    assert read_settings(checkpoint) == {
        "policy": {"settings": {"opening_prior": 1.5}, "chosen_on": "val_seen"},
        "recovery": {"settings": {"confidence_threshold": 0.0}, "chosen_on": "val_seen"},
        "switch": {"settings": {"kind": "linear"}, "fit_on": "forks"}}


@pytest.mark.parametrize("text, words", [
    ("[1, 2]", "a JSON object"),
    ('{"planner": {"settings": {}}}', "planner: not a section of a settings file"),
    ('{"policy": {"settings": 3}}', "policy: a section is an object with its settings"),
    ("{", "not a settings file (JSONDecodeError"),
])
def test_a_bad_settings_file_is_one_error_naming_it(tmp_path, text, words):
    checkpoint = tmp_path / "run.weights.pt"
    settings_path(checkpoint).write_text(text)
    with pytest.raises(DataError) as err:
        read_settings(checkpoint)
    assert str(settings_path(checkpoint)) in str(err.value) and words in str(err.value)
    with pytest.raises(ValueError, match="unknown settings section 'planner'"):
        write_beside(checkpoint, "planner", {})
