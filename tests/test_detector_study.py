"""The progress detector: its label (being lost) on hand-made distances and on real rollouts, and the study on a
few real episodes."""

import shutil

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stratxplore.agents.factory import AgentFactory, AgentOptions
from stratxplore.data.io import settings_path
from stratxplore.env.tasks import fixed_sample, load_task
from stratxplore.experiments.forks import ForkConfig, step_records
from stratxplore.recovery.targets import is_lost

CHECKPOINT = "results/checkpoints/default.weights.pt"


def test_lost_where_no_unvisited_candidate_is_within_3_m():
    assert is_lost(np.array([]), np.array([], dtype=bool))  # a dead end
    assert is_lost(np.array([0.0, 1.0]), np.array([True, True]))  # the way on is stood on already
    assert not is_lost(np.array([5.0, 3.0]), np.array([False, False]))  # 3 m is still on course
    assert is_lost(np.array([5.0, 3.01]), np.array([False, False]))


@given(st.lists(st.tuples(st.floats(0, 20), st.booleans()), max_size=8))
def test_lost_is_every_candidate_off_course_or_visited(candidates):
    d = np.array([c[0] for c in candidates], dtype=float)
    visited = np.array([c[1] for c in candidates], dtype=bool)
    assert is_lost(d, visited) == all(far > 3.0 or seen for far, seen in candidates)


@pytest.fixture(scope="module")
def policy(source, graphs):
    return AgentFactory(source, graphs, AgentOptions(checkpoint=CHECKPOINT)).neural_policy()


def test_the_rollouts_label_lost_and_off_course_on_real_episodes(source, graphs, policy):
    """At the first step the agent stands at the path's start with the path's next node a candidate: not lost
    (though it may be off course, more than 3 m from that node); and being lost goes with being off course."""
    episodes = fixed_sample(load_task("r2r", "val_seen", source, graphs), 16)
    steps = step_records(policy, policy.observations, episodes, graphs, ForkConfig(perturb=0.0), progress=False)
    first = steps["step"] == 0
    assert first.sum() > 8  # most episodes move at their first step
    assert not steps["lost"][first].any()
    assert steps["lost"].dtype == bool and len(steps["lost"]) == len(steps["off_course"]) > first.sum()
    assert steps["lost"][steps["off_course"]].mean() > steps["lost"][~steps["off_course"]].mean()


@pytest.mark.slow
def test_the_detector_study_on_a_few_real_episodes(source, graphs, tmp_path):
    from stratxplore.experiments.studies import DetectorStudy
    from stratxplore.experiments.study import run_study

    for name in ("default.weights.pt", "default.settings.json"):
        shutil.copy(f"results/checkpoints/{name}", tmp_path / name)
    checkpoint = tmp_path / "default.weights.pt"
    before = settings_path(checkpoint).read_bytes()
    study = DetectorStudy(agents=AgentOptions(checkpoint=checkpoint), selection="val_seen", train_episodes=30,
                          episodes=8, thresholds=(0.0, 0.9))
    result, table = run_study(study, source, graphs, tmp_path / "out", progress=False)
    assert result["fit_on"]["episodes"] == 30 and result["fit_on"]["steps"] > 30
    grid = result["grid"]
    assert [r["gain_threshold"] for r in grid["grid"]] == [0.0, 0.9] and grid["alone"]["episodes"] == 8
    assert grid["grid"][0]["fired_pct"] > 0  # some step has a chance of being lost above 0
    assert result["in_use_run"]["episodes"] == 8 and set(result["val_unseen"]) == {"alone", "in use", "detector"}
    for judged in result["detector"].values():
        for m in (judged["progress"], judged["confidence"]):
            assert 0 <= m["auc"] <= 1 and 0 <= m["off_course_auc"] <= 1 and m["steps"] == judged["steps"] > 0
    chosen = grid["grid"][grid["chosen"]]
    assert result["beats_in_use"] == (not grid["off"] and (round(chosen["sr"], 2), round(chosen["spl"], 2))
                                      > (round(result["in_use_run"]["sr"], 2), round(result["in_use_run"]["spl"], 2)))
    assert "### As a detector of being lost" in table and "| val_seen | the progress detector above 0.9" in table
    assert (tmp_path / "out" / "table.md").is_file()
    assert settings_path(checkpoint).read_bytes() == before and not result["saved"]  # a sample saves nothing


@pytest.mark.slow
def test_the_detector_study_runs_against_a_learned_switch_in_use(source, graphs, tmp_path):
    """The R4R checkpoint runs the learned switch: the study runs it with its own model, and judges it as a detector
    beside the confidence and the progress detector."""
    from stratxplore.experiments.studies import DetectorStudy
    from stratxplore.experiments.study import run_study

    study = DetectorStudy(agents=AgentOptions(checkpoint="results/checkpoints/r4r.weights.pt"), dataset="r4r",
                          selection="heldout", train_episodes=10, episodes=4, thresholds=(0.9,), caps=(1, 2),
                          stop_thresholds=(0.05,), max_steps=10)
    result, table = run_study(study, source, graphs, tmp_path / "out", progress=False)
    assert result["in_use"]["switch"] == "learned" and result["in_use_run"]["episodes"] == 4
    assert [(r["gain_threshold"], r["max_explorations"], r["stop_threshold"]) for r in result["grid"]["grid"]] == [
        (0.9, 1, None), (0.9, 1, 0.05), (0.9, 2, None), (0.9, 2, 0.05)]  # the rule in use (off) first
    assert "| heldout | the progress detector above 0.9, at most 2 explorations, stop 0.05 |" in table
    for judged in result["detector"].values():
        assert set(judged) >= {"confidence", "progress", "in_use"}
    assert "| the switch in use (learned, gain above 0.7, at most 1 exploration" in table


def test_the_detector_is_saved_as_the_switch_in_use(source, graphs, tmp_path):
    """What ``study detector`` saves where the detector beats the switch in use: its model beside the checkpoint,
    run as switch=learned above the threshold, at the cap and with the stop rule chosen, the rest as the switch in
    use; and only for a run on the whole selection split that beat it."""
    from stratxplore.experiments.detector_study import fit_detector, save_detector
    from stratxplore.experiments.studies import DetectorStudy
    from stratxplore.recovery.switch_features import FEATURES

    for name in ("r4r.weights.pt", "r4r.settings.json"):
        shutil.copy(f"results/checkpoints/{name}", tmp_path / name)
    checkpoint = tmp_path / "r4r.weights.pt"
    factory = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint))
    in_use = factory.recovery_config("neural")
    assert in_use.switch == "learned" and in_use.max_explorations == 1 and in_use.gain_threshold != 0.8
    rng = np.random.default_rng(0)
    x = rng.normal(size=(600, len(FEATURES)))
    model = fit_detector({"features": x, "lost": x[:, 0] > 0})
    result = {"grid": {"grid": [{"gain_threshold": 0.6, "max_explorations": 1, "stop_threshold": None},
                                {"gain_threshold": 0.8, "max_explorations": 2, "stop_threshold": 0.05}],
                       "chosen": 1, "by": "SR"},
              "fit_on": {"steps": 600, "episodes": 40}}
    save_detector(checkpoint, model, result, in_use, "heldout")

    after = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint))
    config = after.recovery_config("neural")
    assert config.switch == "learned" and config.gain_threshold == 0.8 and config.max_explorations == 2
    assert config.stop_threshold == 0.05 and config.frontier_choice == in_use.frontier_choice
    np.testing.assert_allclose(after.learned_switch().gain(x), model.gain(x))

    whole = DetectorStudy(agents=AgentOptions(checkpoint=checkpoint), dataset="r4r")
    assert whole.saves({"beats_in_use": True}) and not whole.saves({"beats_in_use": False})
    assert not DetectorStudy(agents=AgentOptions(checkpoint=checkpoint), dataset="r4r",
                             episodes=100).saves({"beats_in_use": True})
    assert not DetectorStudy(agents=AgentOptions(checkpoint=checkpoint), dataset="r4r",
                             save=False).saves({"beats_in_use": True})
