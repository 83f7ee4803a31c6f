"""The learned switch: fork labels on a hand-made graph, the model's file (round trip, every field checked), and
a switch that never fires leaving the planner's trajectories as they are."""

import json
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import NoObjects, make_graph
from stratxplore.agents.factory import AgentFactory, AgentOptions
from stratxplore.agents.policy import PolicyAgent, PolicyOutput
from stratxplore.agents.recovery_agent import RecoveryAgent, save_recovery_settings
from stratxplore.data.errors import DataError
from stratxplore.data.io import read_settings, settings_path, write_json_atomic
from stratxplore.data.r2r import Episode
from stratxplore.eval.runner import run_agent
from stratxplore.experiments.forks import (
    ForkConfig,
    collect_forks,
    collected_before,
    forks_made_with,
    perturbation,
    save_forks,
)
from stratxplore.experiments.switch_fit import fork_frontier_decisions, frontier_pick_rates
from stratxplore.experiments.switch_study import keep_learned_switch
from stratxplore.recovery import RecoveryConfig, RecoveryModule
from stratxplore.recovery.config import LEARNED_FEATURES
from stratxplore.recovery.frontier_scorer import fit_frontier_weights
from stratxplore.recovery.learned_switch import (
    LearnedSwitch,
    Tree,
    load_learned_frontier,
    load_learned_switch,
    load_operating_point,
    save_learned_switch,
)
from stratxplore.recovery.relocation import RelocationConfig
from stratxplore.recovery.switch_features import FEATURES


class WrongBranch:
    """On the line v4 - v3 - v0 - v1 - v2 (2 m apart), starting at v0 with the goal v2: it turns toward v3 at the
    start, walks on to v4 unsure of everything, and stops there; from v1 it walks to v2 and stops."""

    name = "scripted"
    episode_fields = ()  # it keeps nothing per episode
    plan = {"v0": ("v3", 0.9), "v3": ("v4", 0.2), "v1": ("v2", 0.9)}

    def reset(self, observations):
        pass

    def evaluate(self, observations):
        out = []
        for o in observations:
            ids = [c.viewpoint_id for c in o.candidates]
            if o.viewpoint not in self.plan:
                out.append(PolicyOutput(np.full(len(ids), 1 / len(ids)), np.ones(len(ids)), True))
                continue
            to, confidence = self.plan[o.viewpoint]
            scores = np.where(np.array(ids) == to, 0.6, 0.4 / max(len(ids) - 1, 1))
            out.append(PolicyOutput(scores / scores.sum(), np.full(len(ids), confidence), False))
        return out


@pytest.fixture
def branch():
    graph = make_graph([(0, 0, 0), (2, 0, 0), (4, 0, 0), (-2, 0, 0), (-4, 0, 0)], [(0, 1), (1, 2), (0, 3), (3, 4)])
    return {"toy": graph}, Episode("toy_0", "toy", 0, ("v0", "v1", "v2"), 0.0, "walk to the end")


def test_a_fork_that_reaches_the_goal_is_labelled_so_exactly(branch):
    graphs, ep = branch
    forks = collect_forks(WrongBranch(), NoObjects(), [ep], graphs, ForkConfig(perturb=0.0), progress=False)
    # Two decisions where the planner moved (v0, v3); at v4 it stopped: nothing to fork there.
    assert forks.step.tolist() == [0, 1]
    # At the start no frontier is older than the step: the fork cannot explore and is the episode itself.
    assert forks.explored.tolist() == [False, True]
    assert forks.continue_success.tolist() == [0.0, 0.0] and forks.continue_distance.tolist() == [8.0, 8.0]
    assert forks.explore_success.tolist() == [0.0, 1.0] and forks.explore_distance.tolist() == [8.0, 0.0]
    assert forks.gain.tolist() == [0.0, 1.0]
    # At v3 the nearest reference node not yet passed (v1) is 4 m away: off course; at the start it is not.
    assert forks.off_course.tolist() == [False, True]
    assert forks.features[1, FEATURES.index("metres walked")] == pytest.approx(2.0)
    assert forks.features[1, FEATURES.index("max S_conf")] == pytest.approx(0.2)


def test_forks_come_after_the_random_move_of_a_perturbed_episode(branch):
    graphs, ep = branch
    config = ForkConfig(perturb=1.0, seed=3)
    p = perturbation(ep, config)
    assert p is not None and p < len(ep.path) - 1
    forks = collect_forks(WrongBranch(), NoObjects(), [ep], graphs, config, progress=False)
    assert (forks.step > p).all()
    assert perturbation(ep, ForkConfig(perturb=0.0)) is None


def test_the_forks_round_trip_through_their_file(branch, tmp_path):
    graphs, ep = branch
    forks = collect_forks(WrongBranch(), NoObjects(), [ep], graphs, ForkConfig(perturb=0.0), progress=False)
    forks.save(tmp_path / "forks.npz")
    back = type(forks).load(tmp_path / "forks.npz")
    assert all(np.array_equal(getattr(back, k), getattr(forks, k)) for k in forks.__dataclass_fields__)


def test_forks_are_read_again_only_where_they_were_made_with_the_same_weights_and_options(branch, tmp_path):
    """An interrupted switch study reads the forks it collected instead of collecting them again: only those
    of the same weights (by digest), task, sample and fork options."""
    graphs, ep = branch
    forks = collect_forks(WrongBranch(), NoObjects(), [ep], graphs, ForkConfig(perturb=0.0), progress=False)
    weights = tmp_path / "a.weights.pt"
    weights.write_bytes(b"weights")
    made_with = forks_made_with(weights, "r2r", 10, ForkConfig(perturb=0.0))
    assert not collected_before(tmp_path / "out", made_with)
    save_forks(tmp_path / "out", forks, made_with)
    assert collected_before(tmp_path / "out", made_with)
    assert not collected_before(tmp_path / "out", forks_made_with(weights, "r2r", 11, ForkConfig(perturb=0.0)))
    assert not collected_before(tmp_path / "out", forks_made_with(weights, "r2r", 10, ForkConfig(perturb=0.5)))
    weights.write_bytes(b"other weights")  # the same path, retrained
    assert not collected_before(tmp_path / "out", forks_made_with(weights, "r2r", 10, ForkConfig(perturb=0.0)))
    (tmp_path / "out" / "forks.json").write_text("{not json")
    assert not collected_before(tmp_path / "out", made_with)


def test_forks_to_the_top_frontiers_label_the_frontier_whose_fork_ended_best():
    """A star: from v0 the planner turns to v3 and walks on to v4; at v3 the frontiers v1 (toward the goal v2) and
    v5 (a dead end where it stops) are both 4 m away. The fork to v1 ends at the goal, the one to v5 does not."""
    graph = make_graph([(0, 0, 0), (2, 0, 0), (4, 0, 0), (-2, 0, 0), (-4, 0, 0), (0, 2, 0)],
                       [(0, 1), (1, 2), (0, 3), (3, 4), (0, 5)])
    ep = Episode("toy_0", "toy", 0, ("v0", "v1", "v2"), 0.0, "walk to the end")
    forks = collect_forks(WrongBranch(), NoObjects(), [ep], {"toy": graph}, ForkConfig(perturb=0.0, ranks=2),
                          progress=False)
    decisions, ids = fork_frontier_decisions(forks)
    assert len(decisions) == 1 and ids.tolist() == ["toy_0"]  # one state (v3) with two frontiers explored
    x, best = decisions[0]
    at_v3 = forks.select(forks.explored & (forks.step == 1))
    assert sorted(at_v3.rank.tolist()) == [0, 1] and at_v3.explore_success.sum() == 1
    assert at_v3.explore_success[at_v3.rank == best].tolist() == [1.0]
    assert x.shape == (2, len(LEARNED_FEATURES))
    assert x[:, LEARNED_FEATURES.index("log(1 + metres)")] == pytest.approx(np.log1p([4.0, 4.0]))


def test_the_learned_frontier_score_picks_what_the_forks_rewarded():
    rng = np.random.default_rng(0)
    decisions = []
    for _ in range(200):  # the fork that ends best is the frontier with the highest S_align, whatever its rank
        x = rng.normal(size=(3, len(LEARNED_FEATURES)))
        decisions.append((x, int(np.argmax(x[:, LEARNED_FEATURES.index("S_align")]))))
    rates = frontier_pick_rates(decisions, fit_frontier_weights(decisions))
    assert rates["decisions"] == 200 and rates["learned"] > 0.95 and rates["score"] < 0.5
    assert frontier_pick_rates([], np.zeros(len(LEARNED_FEATURES)))["learned"] is None


def _data(rng, n=2000):
    x = rng.normal(size=(n, len(FEATURES)))
    return x, np.sign(x[:, 0]) * (x[:, 1] > 0) + 0.1 * rng.normal(size=n)


def _model(rng, n=2000):
    from stratxplore.experiments.switch_fit import fit_trees

    return fit_trees(*_data(rng, n))


def test_the_exported_trees_predict_what_scikit_learn_predicts():
    from sklearn.ensemble import HistGradientBoostingRegressor

    from stratxplore.experiments.switch_fit import TREES, fit_trees

    x, y = _data(np.random.default_rng(0))
    reference = HistGradientBoostingRegressor(**TREES, random_state=0, early_stopping=False).fit(x, y)
    model = fit_trees(x, y)
    probe = np.random.default_rng(1).normal(size=(200, len(FEATURES)))
    assert np.abs(model.gain(probe)).max() > 0.1  # the trees say something
    assert np.allclose(model.gain(probe), reference.predict(probe), atol=1e-9)
    assert np.allclose(model.gain(probe[0]), reference.predict(probe[:1])[0], atol=1e-9)


def test_the_learned_switch_round_trips_beside_its_checkpoint(tmp_path):
    model = _model(np.random.default_rng(1))
    checkpoint = tmp_path / "default.weights.pt"
    path = save_learned_switch(checkpoint, model, fit_on="test")
    assert path == settings_path(checkpoint) == tmp_path / "default.settings.json"
    back = load_learned_switch(checkpoint)
    probe = np.random.default_rng(2).normal(size=(30, len(FEATURES)))
    assert np.array_equal(back.gain(probe), model.gain(probe))
    assert load_learned_switch(tmp_path / "other.weights.pt") is None


def _saved_paper_switch(tmp_path):
    checkpoint = tmp_path / "default.weights.pt"
    checkpoint.write_bytes(b"")  # the factory reads no weights for the settings
    save_recovery_settings(checkpoint, RecoveryConfig(confidence_threshold=0.1, switch_candidates="unvisited",
                                                      stop_threshold=0.05),
                           RelocationConfig(return_steps=1), chosen_on="heldout", relocated_by="kidnaps")
    return checkpoint


def test_a_learned_switch_that_lost_is_kept_beside_the_papers_and_runs_at_its_own_settings(source, graphs,
                                                                                            tmp_path):
    checkpoint = _saved_paper_switch(tmp_path)
    recovery = read_settings(checkpoint)["recovery"]
    model = _model(np.random.default_rng(1))
    chosen = RecoveryConfig(switch="learned", gain_threshold=0.09, max_explorations=2)
    assert load_learned_frontier(checkpoint) is None
    weights = [0.5] * len(LEARNED_FEATURES)
    keep_learned_switch(checkpoint, model, chosen, False, "heldout", "SR", "forks",
                        {"weights": weights, "ranks": 3, "chosen": "score"})
    assert read_settings(checkpoint)["recovery"] == recovery  # the paper's switch stays the one in use
    assert read_settings(checkpoint)["switch"]["in_use"] is False
    assert load_learned_switch(checkpoint) is not None
    assert load_learned_frontier(checkpoint) == tuple(weights)  # kept though the best S was chosen
    factory = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint))
    assert factory.recovery_config("neural").switch == "threshold"
    run = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint, switch={"switch": "learned"}))
    for config in (run.recovery_config("neural"), factory.learned_recovery_config()):
        assert (config.switch, config.gain_threshold, config.max_explorations) == ("learned", 0.09, 2)
        assert (config.confidence_threshold, config.switch_candidates) == (0.1, "unvisited")
        assert config.stop_threshold is None  # chosen without the paper's switch's stop rule, so run without it
    # A switch saved before the operating point held the stop rule was chosen without it too.
    before = read_settings(checkpoint)
    del before["switch"]["operating_point"]["stop_threshold"]
    settings_path(checkpoint).write_text(json.dumps(before))
    assert factory.learned_recovery_config().stop_threshold is None
    stops = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint, switch={"switch": "learned",
                                                                                     "stop_threshold": 0.1}))
    assert stops.recovery_config("neural").stop_threshold == 0.1
    given = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint, switch={"switch": "learned",
                                                                                     "gain_threshold": 0.2}))
    assert given.recovery_config("neural").gain_threshold == 0.2  # what is given for the run comes last
    assert run.relocation_config("neural").return_steps == 1


def test_a_learned_switch_that_won_becomes_the_switch_in_use_relocation_kept(source, graphs, tmp_path):
    checkpoint = _saved_paper_switch(tmp_path)
    chosen = RecoveryConfig(switch="learned", gain_threshold=0.06, max_explorations=1)
    keep_learned_switch(checkpoint, _model(np.random.default_rng(1)), chosen, True, "heldout", "SR", "forks")
    saved = read_settings(checkpoint)["recovery"]
    assert saved["settings"]["switch"] == "learned" and saved["settings"]["gain_threshold"] == 0.06
    assert saved["settings"]["relocated_return_steps"] == 1 and saved["relocated_by"] == "kidnaps"
    config = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint)).recovery_config("neural")
    assert (config.switch, config.gain_threshold, config.max_explorations) == ("learned", 0.06, 1)
    assert config.stop_threshold is None  # the learned switch in use, as it was chosen


def test_bad_learned_frontier_weights_are_one_error_naming_the_file(tmp_path):
    checkpoint = tmp_path / "default.weights.pt"
    path = save_learned_switch(checkpoint, _model(np.random.default_rng(1)), learned_frontier={"weights": [1.0]})
    with pytest.raises(DataError) as err:
        load_learned_frontier(checkpoint)
    assert str(path) in str(err.value) and "frontier_weights" in str(err.value)


@pytest.mark.parametrize("point, words", [({"gain_threshold": "high"}, "gain_threshold"),
                                          ({"confidence_threshold": 0.2}, "operating_point must be a mapping of"),
                                          ([0.1], "operating_point must be a mapping of"),
                                          ({"max_explorations": -1}, "max_explorations")])
def test_a_bad_operating_point_is_one_error_naming_the_file(tmp_path, point, words):
    checkpoint = tmp_path / "default.weights.pt"
    path = save_learned_switch(checkpoint, _model(np.random.default_rng(1)), operating_point={"gain_threshold": 0.1})
    assert load_operating_point(checkpoint) == {"gain_threshold": 0.1, "stop_threshold": None}  # chosen without it
    payload = json.loads(path.read_text())
    payload["switch"]["operating_point"] = point
    path.write_text(json.dumps(payload))
    with pytest.raises(DataError) as err:
        load_operating_point(checkpoint)
    assert str(path) in str(err.value) and words in str(err.value)


@pytest.mark.parametrize("change, words", [
    (lambda p: p["switch"]["settings"].update(features=["max S_conf"]), "features must be exactly"),
    (lambda p: p["switch"]["settings"].update(kind="forest"), "kind must be 'trees' or 'linear'"),
    (lambda p: p["switch"]["settings"].update(base=float("nan")), "base must be finite"),
    (lambda p: p["switch"]["settings"]["trees"][0]["value"].__setitem__(0, "x"), "value must be numbers"),
    (lambda p: p["switch"]["settings"]["trees"][0]["left"].__setitem__(0, 0), "left must name a later node"),
    (lambda p: p["switch"]["settings"]["trees"][0]["feature"].__setitem__(0, len(FEATURES)), "feature must be -1"),
    (lambda p: p["switch"]["settings"]["trees"][0].pop("right"), "right is missing"),
    (lambda p: p["switch"]["settings"].update(trees=[]), "trees must be a non-empty list"),
])
def test_a_bad_learned_switch_file_is_one_error_naming_the_file(tmp_path, change, words):
    model = _model(np.random.default_rng(1))
    checkpoint = tmp_path / "default.weights.pt"
    path = save_learned_switch(checkpoint, model)
    payload = json.loads(path.read_text())
    change(payload)
    path.write_text(json.dumps(payload))
    with pytest.raises(DataError) as err:
        load_learned_switch(checkpoint)
    assert str(path) in str(err.value) and words in str(err.value)


def _recursive(tree: Tree, x: np.ndarray, at: int = 0) -> float:
    if tree.feature[at] < 0:
        return float(tree.value[at])
    nxt = tree.left[at] if x[tree.feature[at]] <= tree.threshold[at] else tree.right[at]
    return _recursive(tree, x, int(nxt))


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-3, 3), min_size=len(FEATURES), max_size=len(FEATURES)))
def test_a_tree_is_walked_as_a_tree_is_read(row):
    model = _model(np.random.default_rng(4))
    x = np.array(row)
    assert model.gain(x) == pytest.approx(model.base + sum(_recursive(t, x) for t in model.trees))


def test_a_switch_that_always_says_continue_gives_the_planners_trajectories(source, graphs, val_seen):
    from stratxplore.agents.factory import AgentFactory, AgentOptions

    factory = AgentFactory(source, graphs, AgentOptions(checkpoint="results/checkpoints/default.weights.pt"))
    policy = factory.neural_policy()
    never = LearnedSwitch("linear", -1.0, mean=np.zeros(len(FEATURES)), scale=np.ones(len(FEATURES)),
                          weights=np.zeros(len(FEATURES)))
    episodes = val_seen[:24]
    agent = RecoveryAgent(policy, policy.observations, RecoveryConfig(switch="learned"), learned=never)
    wrapped = run_agent(agent, episodes, graphs, max_steps=15, progress=False)
    alone = run_agent(PolicyAgent(policy), episodes, graphs, max_steps=15, progress=False)
    assert [t["trajectory"] for t in wrapped] == [t["trajectory"] for t in alone]
    assert all(t["recovery"] == [] for t in wrapped)
    # ... and one that always says explore does explore.
    always = LearnedSwitch("linear", 1.0, mean=never.mean, scale=never.scale, weights=never.weights)
    agent = RecoveryAgent(policy, policy.observations, RecoveryConfig(switch="learned"), learned=always)
    assert any(t["recovery"] for t in run_agent(agent, episodes, graphs, max_steps=15, progress=False))


def test_the_learned_switch_crossed_with_the_stop_rule_chooses_a_triple_and_prefers_the_rule_off(monkeypatch):
    """``study switch --stop-thresholds``: every (gain threshold, cap) run with the stop rule off and at each P, the
    best by SR then SPL; at equal runs the rule off, then the lower P; the chosen config carries the rule."""
    from stratxplore.experiments import recovery_study, switch_study

    model = LearnedSwitch("linear", 0.0, mean=np.zeros(len(FEATURES)), scale=np.ones(len(FEATURES)),
                          weights=np.zeros(len(FEATURES)))
    monkeypatch.setattr(switch_study, "fit", lambda kind, forks, seed: model)  # the runs are faked: no forks
    monkeypatch.setattr(switch_study, "cross_validate", lambda *a, **k: {})
    monkeypatch.setattr(switch_study, "feature_table", lambda forks: {})
    forks = scans = None
    # (gain threshold, stop_threshold) -> (SR, SPL); the planner alone (the paper's switch at 0) 40 / 35.
    metrics = {(0.0, None): (41.0, 35.0), (0.0, 0.05): (42.0, 33.0), (0.0, 0.1): (41.0, 35.0),
               (0.1, None): (40.5, 35.0), (0.1, 0.05): (43.0, 34.5), (0.1, 0.1): (43.0, 34.5)}

    def fake_run(policy, observations, config, episodes, graphs, max_steps, progress, learned=None):
        if config.switch == "threshold":  # the planner alone
            return {"sr": 40.0, "spl": 35.0, "tl": 0.0, "fired_pct": 0.0, "explorations_per_episode": 0.0}
        sr, spl = metrics[config.gain_threshold, config.stop_threshold]
        return {"sr": sr, "spl": spl, "tl": 0.0, "fired_pct": 1.0, "explorations_per_episode": 0.1}

    monkeypatch.setattr(recovery_study, "wrapped_run", fake_run)
    choose = switch_study.choose_switch
    result = choose(None, None, forks, scans, [], {}, ("linear",), (0.1, 0.0), (1,), stops=(0.1, 0.05))
    grid = result["grids"]["linear"]["grid"]
    assert [(r["gain_threshold"], r["stop_threshold"]) for r in grid] == [
        (0.0, None), (0.0, 0.05), (0.0, 0.1), (0.1, None), (0.1, 0.05), (0.1, 0.1)]
    # 0.0 at 0.05 loses 2 SPL (the tolerance is 1); 0.1 at 0.05 and at 0.1 tie: the lower P.
    assert (result["chosen"]["gain_threshold"], result["config"].stop_threshold) == (0.1, 0.05)
    assert "then the stop rule off" in result["grids"]["linear"]["by"]
    metrics[0.1, 0.05] = metrics[0.1, 0.1] = (41.0, 35.0)  # equal to 0.0 with the rule off: the rule off wins
    tie = choose(None, None, forks, scans, [], {}, ("linear",), (0.0, 0.1), (1,), stops=(0.05, 0.1))
    assert (tie["config"].gain_threshold, tie["config"].stop_threshold) == (0.0, None)
    assert "linear, gain above 0, cap 1, the stop rule off" in switch_study.switch_markdown({**tie, **{
        "checkpoint": "c", "chosen_on": "heldout", "selection_episodes": 9, "by": "rule", "detector": {}, "forks": {
            "rows": 1, "episodes": 1, "perturb": 0.0, "wins": 0, "loses": 0, "same": 1, "shift": {}}}})
    without = choose(None, None, forks, scans, [], {}, ("linear",), (0.0, 0.1), (1,))
    assert [r["stop_threshold"] for r in without["grids"]["linear"]["grid"]] == [None, None]
    table = switch_study.switch_markdown({**result, "checkpoint": "c", "chosen_on": "heldout",
                                          "selection_episodes": 9, "by": "rule", "detector": {}, "forks": {
                                              "rows": 1, "episodes": 1, "perturb": 0.0, "wins": 0, "loses": 0,
                                              "same": 1, "shift": {}}})
    assert "linear, gain above 0.1, cap 1, stop at 0.05" in table
    assert "| kind | gain above | cap | stop at | SR |" in table and "| linear | 0 | 1 | off | 41.00 |" in table


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 1), st.booleans()), max_size=5), st.sampled_from([0.0, 0.25, 0.5, 1.0]),
       st.sampled_from(["all", "unvisited"]))
def test_the_papers_switch_read_from_the_features_fires_where_it_fires(candidates, threshold, tested):
    """``paper_switch_fires`` (the paper's switch judged as a detector from the recorded features) agrees with the
    switch's own test, ``should_explore`` over the candidates it reads, dead ends and c_thresh 0 included."""
    from stratxplore.experiments.switch_study import paper_switch_fires
    from stratxplore.recovery.switch import should_explore

    confidences = np.array([c for c, _ in candidates])
    unvisited = np.array([not v for _, v in candidates], dtype=bool)
    x = np.zeros((1, len(FEATURES)))
    x[0, FEATURES.index("candidates")] = len(candidates)
    x[0, FEATURES.index("unvisited candidates")] = unvisited.sum()
    x[0, FEATURES.index("max S_conf")] = confidences.max() if len(candidates) else 0.0
    x[0, FEATURES.index("max S_conf unvisited")] = confidences[unvisited].max() if unvisited.any() else 0.0
    config = RecoveryConfig(confidence_threshold=threshold, switch_candidates=tested)
    read = confidences[unvisited] if tested == "unvisited" else confidences
    assert bool(paper_switch_fires(x, config)[0]) == should_explore(read, threshold)


def test_the_learned_switch_needs_its_model():
    with pytest.raises(ValueError, match="switch='learned' needs the learned switch"):
        RecoveryModule(np.zeros((0, 4)), 4, RecoveryConfig(switch="learned"))


@pytest.mark.slow
def test_the_switch_study_on_a_few_real_episodes(source, graphs, tmp_path):
    """Forks of a few train episodes, both kinds fit, the choice on a val_seen sample (so nothing is saved), the
    detector on both splits; then the forks read back instead of collected give the same choice."""
    import shutil

    from stratxplore.agents.factory import AgentOptions
    from stratxplore.experiments.studies import SwitchStudy
    from stratxplore.experiments.study import run_study

    for name in ("default.weights.pt", "default.settings.json"):
        shutil.copy(f"results/checkpoints/{name}", tmp_path / name)
    checkpoint = tmp_path / "default.weights.pt"
    # The paper's switch calibrated for the weights before: the learned one must beat it on the selection split.
    save_recovery_settings(checkpoint, RecoveryConfig(confidence_threshold=0.0, switch_candidates="unvisited",
                                                      stop_threshold=0.1))
    before = settings_path(checkpoint).read_bytes()
    study = SwitchStudy(agents=AgentOptions(checkpoint=checkpoint), selection="val_seen", train_episodes=10,
                        episodes=8, thresholds=(-1.0, 0.0), caps=(1,),
                        frontier_ranks=2)
    result, table = run_study(study, source, graphs, tmp_path / "out", progress=False)
    assert 0 < result["forks"]["episodes"] <= 10 and result["forks"]["rows"] > 10  # some stop at once
    # The forks to the two best frontiers teach a frontier choice, run against the best S on the selection.
    frontier = result["frontier"]
    assert frontier["ranks"] == 2 and frontier["decisions"] > 0 and set(frontier["runs"]) == {"score", "learned"}
    assert frontier["chosen"] in ("score", "learned") and len(frontier["weights"]) == len(LEARNED_FEATURES)
    assert "### The frontier choice learned from forks to the top 2 frontiers" in table
    saved = result["saved_switch"]
    assert saved["confidence_threshold"] == 0.0 and saved["run"]["episodes"] == 8
    assert saved["kept"] == ("learned" if (round(frontier["runs"][frontier["chosen"]]["sr"], 2),
                                           round(frontier["runs"][frontier["chosen"]]["spl"], 2))
                             > (round(saved["run"]["sr"], 2), round(saved["run"]["spl"], 2)) else "saved")
    assert "The paper's switch saved for the checkpoint before (c_thresh 0 over unvisited candidates, the stop rule " \
           "at 0.1)" in table
    assert set(result["grids"]) == {"trees", "linear"} and result["kind"] in ("trees", "linear")
    assert len(result["grids"]["trees"]["grid"]) == 2
    # A threshold of -1 fires at every decision the cap allows: it explores in some episode.
    assert max(r["fired_pct"] for r in result["grids"]["linear"]["grid"]) > 0
    assert set(result["detector"]) == {"val_seen", "val_unseen"}
    assert 0 <= result["detector"]["val_unseen"]["learned"]["auc"] <= 1
    assert "### The learned switch as a detector" in table
    assert (tmp_path / "out" / "forks.npz").is_file() and (tmp_path / "out" / "table.md").is_file()
    assert settings_path(checkpoint).read_bytes() == before  # chosen on a sample: nothing saved
    # Again in the same folder, the grid crossed with the stop rule: the forks are read, not collected again, so the
    # runs with the rule off are the first study's.
    forks_file = (tmp_path / "out" / "forks.npz").read_bytes()
    again, table = run_study(replace(study, stop_thresholds=(0.1,)), source, graphs, tmp_path / "out",
                             progress=False)
    assert (tmp_path / "out" / "forks.npz").read_bytes() == forks_file
    for kind, grid in again["grids"].items():
        assert [r["stop_threshold"] for r in grid["grid"]] == [None, 0.1, None, 0.1]
        assert [r["sr"] for r in grid["grid"] if r["stop_threshold"] is None] == [
            r["sr"] for r in result["grids"][kind]["grid"]]
    assert again["config"]["stop_threshold"] == again["chosen"]["stop_threshold"]
    assert "| kind | gain above | cap | stop at |" in table


@pytest.mark.slow
def test_study_confidence_judges_a_saved_learned_switch_as_a_detector(source, graphs, tmp_path):
    import shutil

    from stratxplore.agents.factory import AgentOptions
    from stratxplore.experiments.studies import ConfidenceStudy
    from stratxplore.experiments.study import run_study

    shutil.copy("results/checkpoints/default.weights.pt", tmp_path / "default.weights.pt")
    checkpoint = tmp_path / "default.weights.pt"
    chosen = read_settings("results/checkpoints/default.weights.pt")
    write_json_atomic(settings_path(checkpoint), {k: chosen[k] for k in ("policy", "recovery")})  # no model yet
    study = ConfidenceStudy(agents=AgentOptions(checkpoint=checkpoint), split="val_seen", episodes=12)
    result, table = run_study(study, source, graphs, None, progress=False)
    assert "learned_switch" not in result and "learned switch" not in table
    # The paper's switch in use, at its saved operating point, is judged as a detector on the same steps.
    paper = result["paper_switch"]
    assert paper["confidence_threshold"] == chosen["recovery"]["settings"]["confidence_threshold"]
    assert paper["steps"] > 0 and 0 <= paper["paper"]["fired_pct"] <= 100
    assert f"### The paper's switch as a detector (c_thresh {paper['confidence_threshold']:g} over" in table
    # A switch whose gain is 1 - max S_conf: as a detector it is the confidence itself.
    weights = np.zeros(len(FEATURES))
    weights[FEATURES.index("max S_conf")] = -1.0
    save_learned_switch(checkpoint, LearnedSwitch("linear", 1.0, mean=np.zeros(len(FEATURES)),
                                                  scale=np.ones(len(FEATURES)), weights=weights))
    result, table = run_study(study, source, graphs, None, progress=False)
    judged = result["learned_switch"]
    assert judged["learned"]["auc"] == pytest.approx(judged["confidence_auc"])
    assert "### The learned switch as a detector" in table
