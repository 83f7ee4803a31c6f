"""The training-free landmark policy, its calibration, and the recovery study on a slice of real episodes."""

import numpy as np
import pytest

from stratxplore.agents.heuristic import HeuristicConfig, LandmarkPolicy, _logistic_fit, calibrate
from stratxplore.agents.policy import PolicyAgent
from stratxplore.env.batch import BatchEnv
from stratxplore.env.tasks import load_task
from stratxplore.experiments.recovery_study import recovery_study, study_markdown
from stratxplore.features.provider import ObjectObservations


@pytest.fixture(scope="module")
def observations(source, minilm):
    return ObjectObservations(source, minilm)


@pytest.fixture(scope="module")
def calibrated(observations, source, graphs):
    return calibrate(observations, load_task("r2r", "train", source, graphs), graphs, samples=300)


def test_logistic_fit_recovers_known_weights():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(4000, 2))
    p = 1 / (1 + np.exp(-(x @ np.array([2.0, -1.0]) + 0.5)))
    w = _logistic_fit(x, p)  # soft targets: the exact probabilities
    assert np.allclose(w, [2.0, -1.0, 0.5], atol=1e-6)


@pytest.mark.slow
def test_calibration_sets_moves_and_weights(calibrated):
    assert calibrated.expected_moves == 5  # R2R references have 5 edges on average
    assert len(calibrated.calibration) == 5 and any(w != 0 for w in calibrated.calibration)


def test_policy_outputs_are_distributions_and_it_stops(observations, source, graphs, calibrated):
    episodes = load_task("r2r", "val_seen", source, graphs)[:20]
    policy = LandmarkPolicy(observations, calibrated)
    env = BatchEnv(graphs)
    obs = env.reset(episodes)
    policy.reset(obs)
    agent = PolicyAgent(policy)
    for _ in range(calibrated.expected_moves + 1):
        for o, out in zip(obs, policy.evaluate(obs)):
            if o.done:
                continue
            assert out.action_scores.sum() == pytest.approx(1) and (out.action_scores >= 0).all()
            assert ((out.confidences > 0) & (out.confidences < 1)).all()
        obs = env.step(agent.act(obs))
    assert env.done  # every episode stopped by expected_moves


def test_recovery_study_counts_are_consistent(observations, source, graphs, calibrated):
    episodes = load_task("r2r", "val_seen", source, graphs)[:60]
    result = recovery_study(episodes, graphs, observations, calibrated, progress=False)
    sw = result["switch"]
    assert result["without_recovery"]["episodes"] == result["with_recovery"]["episodes"] == 60
    assert 0 <= sw["helped"] + sw["hurt"] <= sw["episodes_where_it_fired"] <= 60
    assert sw["explorations"] >= sw["episodes_where_it_fired"]
    table = study_markdown({"val_seen": result})
    assert table.count("| val_seen |") == 2


def test_an_uncalibrated_policy_never_explores_when_confident(observations, source, graphs):
    # With zero weights and a positive bias every confidence is above 0.5: the switch never fires.
    confident = HeuristicConfig(calibration=(0.0, 0.0, 0.0, 0.0, 5.0))
    episodes = load_task("r2r", "val_seen", source, graphs)[:30]
    result = recovery_study(episodes, graphs, observations, confident, progress=False)
    assert result["switch"]["explorations"] == 0
    assert result["with_recovery"]["sr"] == result["without_recovery"]["sr"]
