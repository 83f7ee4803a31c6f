"""The learned frontier choice: its features, its fit (a conditional logit), and the switch acting on it."""

import numpy as np
import pytest

from stratxplore.recovery import FrontierScore, RecoveryConfig, RecoveryModule, StepInput
from stratxplore.recovery.config import LEARNED_FEATURES
from stratxplore.recovery.frontier_scorer import fit_frontier_weights, frontier_features, learned_choice


def _frontier(node, **values):
    fields = {"t_obs": 0, "action": 0.5, "recency": 1.0, "novelty": 1.0, "alignment": 0.0, "score": 1.0,
              "probability": 0.5, **values}
    return FrontierScore(node, **fields)


def test_features_follow_the_declared_order():
    f = _frontier("x", action=0.3, recency=0.8, novelty=np.e, alignment=0.2, probability=0.6, distance=np.e - 1,
                  confidence=0.7, planner=np.exp(-2.0))
    x = frontier_features([f, _frontier("y")])
    assert x.shape == (2, len(LEARNED_FEATURES))
    assert np.allclose(x[0], [0.3, 0.8, 1.0, 0.2, 0.6, 1.0, 0.7, -2.0])
    assert x[1, LEARNED_FEATURES.index("log planner score")] == pytest.approx(np.log(1e-6))  # not scored: the floor


def test_the_fit_recovers_a_conditional_logit_it_was_drawn_from():
    rng = np.random.default_rng(0)
    k = len(LEARNED_FEATURES)
    truth = np.zeros(k)
    truth[LEARNED_FEATURES.index("log(1 + metres)")] = -3.0  # nearer is better ...
    truth[LEARNED_FEATURES.index("S_conf")] = 2.0  # ... and so is a confident planner
    decisions = []
    for _ in range(3000):
        x = rng.normal(size=(int(rng.integers(2, 6)), k))
        p = np.exp(x @ truth)
        decisions.append((x, int(rng.choice(len(x), p=p / p.sum()))))
    weights = fit_frontier_weights(decisions, l2=1e-6)
    assert np.abs(weights - truth).max() < 0.25
    # Single-frontier decisions carry nothing to learn; none at all is an error.
    with pytest.raises(ValueError, match="more than one frontier"):
        fit_frontier_weights([(np.zeros((1, k)), 0)])


def test_the_learned_choice_explores_where_its_weights_point():
    def explore(config):
        """a sees b (1 m), c (4 m) and e (2 m); the agent walks a -> b -> d; at d nobody is confident."""
        module = RecoveryModule(np.zeros((0, 2)), 2, config)
        module.step(StepInput("a", ["b", "c", "e"], [0.3, 0.6, 0.1], [0.9, 0.2, 0.8], lengths=[1.0, 4.0, 2.0]))
        module.step(StepInput("b", ["a", "d"], [0.5, 0.5], [0.9, 0.9], lengths=[1.0, 1.0]))
        return module.step(StepInput("d", ["b"], [1.0], [0.1], lengths=[1.0]))

    def weights(**named):
        return tuple(named.get(n, 0.0) for n in LEARNED_FEATURES)

    paper = explore(RecoveryConfig())
    assert paper.selection.target == "c"  # the largest S_act
    nearer = weights(**{"log(1 + metres)": -1.0})
    by_distance = explore(RecoveryConfig(frontier_choice="learned", frontier_weights=nearer))
    assert by_distance.selection.target == "e" and by_distance.route == ["b", "a", "e"]  # 4 m against 6 m
    assert [f.distance for f in paper.selection.ranked] == [6.0, 4.0]  # d -> b -> a -> c, and -> e
    assert [f.confidence for f in paper.selection.ranked] == [0.2, 0.8]
    assert learned_choice(paper.selection.ranked, weights(S_act=1.0)) == 0
    with pytest.raises(ValueError, match="needs frontier_weights"):
        explore(RecoveryConfig(frontier_choice="learned"))


def test_frontier_weights_from_json_are_a_tuple_of_the_right_length():
    config = RecoveryConfig(frontier_choice="learned", frontier_weights=[0] * len(LEARNED_FEATURES))
    assert config.frontier_weights == (0.0,) * len(LEARNED_FEATURES)
    assert hash(config)  # configs key the ablations' runs
    with pytest.raises(ValueError, match="one per feature"):
        RecoveryConfig(frontier_weights=(1.0, 2.0))


def test_learned_weights_travel_with_the_switch_settings_beside_the_checkpoint(tmp_path):
    from dataclasses import replace

    from stratxplore.agents.recovery_agent import load_recovery_settings, save_recovery_settings, split_settings
    from stratxplore.recovery import RelocationConfig

    config = RecoveryConfig(confidence_threshold=0.2, frontier_choice="learned",
                            frontier_weights=tuple(np.linspace(-1, 1, len(LEARNED_FEATURES))))
    relocation = RelocationConfig(return_steps=2, return_threshold=0.7)
    save_recovery_settings(tmp_path / "run.weights.pt", config, relocation)
    own, read = split_settings(load_recovery_settings(tmp_path / "run.weights.pt"))
    assert replace(RecoveryConfig(), **own) == config and read == relocation
