"""The switch's open questions as options: whose confidence it reads, a cap, a cooldown, free routes."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stratxplore.data.io import settings_path
from stratxplore.eval.runner import run_agent
from stratxplore.recovery import RecoveryConfig, RecoveryModule, Relocation, RelocationConfig, StepInput
from stratxplore.recovery.config import LEARNED_FEATURES

CHECKPOINT = Path(__file__).resolve().parents[1] / "results" / "checkpoints" / "default.weights.pt"


def walk(config: RecoveryConfig, confidences: list[float]) -> list[bool]:
    """A chain a0 - a1 - ... where each step offers the next node and a fresh side frontier; returns, per step,
    whether the module explored."""
    module = RecoveryModule(np.zeros((0, 2)), 2, config)
    out = []
    for t, c in enumerate(confidences):
        out.append(module.step(StepInput(f"a{t}", [f"a{t + 1}", f"s{t}"], [0.6, 0.4], [c, c])).explore)
    return out


def test_unvisited_reads_only_the_candidates_not_visited():
    steps = [StepInput("a", ["b", "c"], [0.5, 0.5], [0.9, 0.9]), StepInput("b", ["a", "d"], [0.5, 0.5], [0.9, 0.1])]
    for mode, explores in (("all", False), ("unvisited", True)):
        module = RecoveryModule(np.zeros((0, 2)), 2, RecoveryConfig(switch_candidates=mode))
        module.step(steps[0])
        # At b, a is visited (confident, 0.9) and d is new (0.1): only "unvisited" ignores a.
        assert module.step(steps[1]).explore is explores


def test_cap_and_cooldown():
    low = [0.1] * 8
    assert walk(RecoveryConfig(), low)[1:] == [True] * 7  # the paper: whenever no candidate is confident
    assert sum(walk(RecoveryConfig(max_explorations=2), low)) == 2
    assert walk(RecoveryConfig(max_explorations=0), low) == [False] * 8
    fired = walk(RecoveryConfig(cooldown=2), low)
    assert [t for t, f in enumerate(fired) if f] == [1, 4, 7]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=1, max_size=25), st.one_of(st.none(), st.integers(0, 4)),
       st.integers(0, 3), st.floats(0.05, 0.95))
def test_explorations_respect_cap_and_cooldown(confidences, cap, cooldown, threshold):
    config = RecoveryConfig(confidence_threshold=threshold, max_explorations=cap, cooldown=cooldown)
    fired = [t for t, f in enumerate(walk(config, confidences)) if f]
    assert cap is None or len(fired) <= cap
    assert all(b - a > cooldown for a, b in zip(fired, fired[1:]))
    assert all(confidences[t] < threshold for t in fired)  # it never fires while a candidate is confident


def test_a_lost_agent_that_would_rather_stop_stops_instead_of_exploring():
    """``stop_threshold`` (not the paper's): where the switch fires, the planner's stop probability decides between
    stopping here and exploring; it is read only where the switch fires."""
    def decide(stop_threshold, stop_probability, confidence=0.1):
        module = RecoveryModule(np.zeros((0, 2)), 2, RecoveryConfig(stop_threshold=stop_threshold))
        module.step(StepInput("a0", ["a1", "s0"], [0.6, 0.4], [0.9, 0.9]))
        return module.step(StepInput("a1", ["a2", "s1"], [0.6, 0.4], [confidence, confidence],
                                     stop_probability=stop_probability))

    assert decide(0.3, 0.4).stop and not decide(0.3, 0.4).explore
    assert decide(0.3, 0.3).stop  # at the threshold
    assert decide(0.3, 0.2).explore and not decide(0.3, 0.2).stop
    assert decide(None, 0.99).explore  # the paper: always explore
    assert decide(0.3, None).explore  # a planner without a stop probability
    assert not decide(0.3, 0.99, confidence=0.9).stop  # a confident candidate: the planner acts
    with pytest.raises(ValueError):
        RecoveryConfig(stop_threshold=1.5)


def test_after_a_relocation_the_switch_reads_its_relocated_thresholds_for_the_rest_of_the_episode():
    """``RelocationConfig.threshold`` and ``stop_threshold`` (not the paper's) replace c_thresh and the stop
    threshold from the first step the agent reports ``relocated`` on; before it, and without them, nothing changes."""
    def decisions(config, relocation, relocated_at, stop_probability=0.2):
        module = Relocation(RecoveryModule(np.zeros((0, 2)), 2, config), relocation)
        return [module.step(StepInput(f"a{t}", [f"a{t + 1}", f"s{t}"], [0.6, 0.4], [0.3, 0.3],
                                      stop_probability=stop_probability,
                                      expected="elsewhere" if t == relocated_at else None))
                for t in range(6)]

    low, moved = RecoveryConfig(confidence_threshold=0.2), RelocationConfig(threshold=0.5)
    assert moved.switch(replace(low, stop_threshold=0.3)) == replace(low, confidence_threshold=0.5,
                                                                     stop_threshold=0.3)
    assert [d.explore for d in decisions(low, moved, 3)] == [False] * 3 + [True] * 3
    assert not any(d.explore for d in decisions(low, moved, None))
    assert not any(d.explore for d in decisions(low, RelocationConfig(), 3))
    stops = replace(moved, stop_threshold=0.1)
    assert [(d.explore, d.stop) for d in decisions(low, stops, 3)][2:4] == [(False, False), (False, True)]
    assert [d.explore for d in decisions(low, stops, 3, stop_probability=0.05)][3:] == [True] * 3
    # explores=False: where it fires after the relocation and does not stop, the planner acts.
    stay = replace(stops, explores=False)
    assert not any(d.explore for d in decisions(low, stay, 3, stop_probability=0.05))
    assert [d.stop for d in decisions(low, stay, 3)] == [False] * 3 + [True] * 3
    half = RecoveryConfig(confidence_threshold=0.5)
    unmoved = decisions(half, RelocationConfig(explores=False), None)
    plain = RecoveryModule(np.zeros((0, 2)), 2, half)
    assert [d.explore for d in unmoved] == [plain.step(StepInput(f"a{t}", [f"a{t + 1}", f"s{t}"], [0.6, 0.4],
                                                                 [0.3, 0.3])).explore for t in range(6)]
    assert any(d.explore for d in unmoved)
    # The stop threshold before the relocation stays in force where no relocated one is set.
    before = RecoveryConfig(confidence_threshold=0.4, stop_threshold=0.1)
    assert all(d.stop for d in decisions(before, moved, 3)[1:])
    for name in ("threshold", "stop_threshold"):
        with pytest.raises(ValueError, match=f"relocated_{name}"):
            RelocationConfig(**{name: 1.5})


@pytest.mark.slow
def test_the_wrapped_agent_stops_where_the_switch_says_stop(val_seen, graphs, source, minilm):
    """A planner unsure of every move and fairly sure it should stop, yet never stopping itself: with
    ``stop_threshold`` each episode ends where it starts, at the switch's first decision; without, it explores."""
    from stratxplore.agents.policy import PolicyOutput
    from stratxplore.agents.recovery_agent import RecoveryAgent
    from stratxplore.features.provider import ObjectObservations

    class Unsure:
        name = "unsure"

        def reset(self, observations):
            pass

        def evaluate(self, observations):
            return [PolicyOutput(np.full(len(o.candidates), 1 / len(o.candidates)), np.full(len(o.candidates), 0.1),
                                 False, stop_probability=0.4) for o in observations]

    def path_lengths(threshold):
        agent = RecoveryAgent(Unsure(), ObjectObservations(source, minilm), RecoveryConfig(stop_threshold=threshold))
        return [len(t["trajectory"]) for t in run_agent(agent, val_seen[:3], graphs, max_steps=4, progress=False)]

    assert path_lengths(0.3) == [1, 1, 1]
    assert all(n > 1 for n in path_lengths(None))


def test_bad_switch_options_are_errors():
    with pytest.raises(ValueError):
        RecoveryConfig(max_explorations=-1)
    with pytest.raises(ValueError):
        RecoveryConfig(cooldown=-2)
    with pytest.raises(ValueError):
        RecoveryConfig(switch_candidates="some")


class Walker:
    """Always moves to its first candidate; marks the first ``free`` actions of each episode as not charged."""

    name = "walker"

    def __init__(self, free: int):
        self.free, self.free_actions = free, {}

    def reset(self, observations):
        self.free_actions = {o.instr_id: 0 for o in observations}

    def act(self, observations):
        for o in observations:
            if not o.done and self.free_actions[o.instr_id] < self.free:
                self.free_actions[o.instr_id] += 1
        return [o.candidates[0].viewpoint_id for o in observations]


@pytest.mark.parametrize("free,moves", [(0, 5), (3, 8), (20, 10)])
def test_free_actions_are_not_charged_to_the_budget(val_seen, graphs, free, moves):
    trajectories = run_agent(Walker(free), val_seen[:4], graphs, max_steps=5, progress=False)
    # Each move adds one pose; at most 2 * max_steps actions in all.
    assert [len(t["trajectory"]) - 1 for t in trajectories] == [moves] * 4


def test_an_episode_out_of_budget_is_handed_to_the_agent_as_done(val_seen, graphs):
    """While another episode of its batch still moves, an episode out of budget must not be asked to act: recovery
    logged explorations there that were never walked (and the planner scored steps nobody took)."""

    class Spy(Walker):
        def reset(self, observations):
            super().reset(observations)
            self.first, self.asked = observations[0].instr_id, []

        def act(self, observations):
            self.free_actions[self.first] = 3  # only the first episode has free actions
            self.asked += [(o.instr_id, o.step) for o in observations if not o.done]
            return [o.candidates[0].viewpoint_id for o in observations]

    spy = Spy(0)
    trajectories = run_agent(spy, val_seen[:3], graphs, max_steps=5, progress=False)
    assert [len(t["trajectory"]) - 1 for t in trajectories] == [8, 5, 5]
    assert max(step for iid, step in spy.asked if iid != spy.first) == 4  # its fifth action was its last


# The calibrated threshold, saved beside the checkpoint.
def test_settings_beside_the_checkpoint_round_trip_and_overrides_win(tmp_path, source, graphs):
    from stratxplore.agents.factory import AgentFactory, AgentOptions
    from stratxplore.agents.heuristic import HEURISTIC_SWITCH
    from stratxplore.agents.recovery_agent import (
        load_recovery_settings,
        save_recovery_settings,
    )
    from stratxplore.data.errors import DataError

    checkpoint = tmp_path / "run.weights.pt"
    assert settings_path(checkpoint) == tmp_path / "run.settings.json"
    assert load_recovery_settings(checkpoint) == {}
    save_recovery_settings(checkpoint, RecoveryConfig(confidence_threshold=0.3, max_explorations=1), chosen_on="x")
    assert load_recovery_settings(checkpoint)["confidence_threshold"] == 0.3
    factory = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint))
    assert factory.recovery_config("neural") == RecoveryConfig(confidence_threshold=0.3, max_explorations=1)
    # heuristic+recovery ignores the planner's file: it runs the switch chosen for it; None is the paper's
    assert factory.recovery_config("heuristic") == RecoveryConfig(**HEURISTIC_SWITCH["r2r"]) != RecoveryConfig()
    r4r = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint, dataset="r4r"))
    assert r4r.recovery_config("heuristic") == RecoveryConfig(**HEURISTIC_SWITCH["r4r"])
    assert factory.recovery_config(None) == RecoveryConfig()
    given = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint, switch={
        "confidence_threshold": 0.7}))
    assert given.recovery_config("neural") == RecoveryConfig(confidence_threshold=0.7, max_explorations=1)
    assert given.recovery_config("heuristic") == RecoveryConfig(**{**HEURISTIC_SWITCH["r2r"],
                                                                   "confidence_threshold": 0.7})
    paper = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint, chosen_switch=False))
    assert paper.recovery_config("neural") == paper.recovery_config("heuristic") == RecoveryConfig()
    with pytest.raises(ValueError, match="no chosen switch"):
        factory.recovery_config("random")
    settings_path(checkpoint).write_text('{"recovery": {"settings": {"confidence_threshold": 3}}}')
    with pytest.raises(DataError, match="run.settings.json"):
        load_recovery_settings(checkpoint)
    settings_path(checkpoint).write_text('{"recovery": {"settings": {"c_thresh": 0.3}}}')
    with pytest.raises(DataError, match="unknown RecoveryConfig fields"):
        load_recovery_settings(checkpoint)


@pytest.mark.slow
def test_calibration_on_a_few_real_episodes(tmp_path, capsys):
    from pathlib import Path

    from stratxplore.agents.recovery_agent import RELOCATED_FIELDS, load_recovery_settings
    from stratxplore.cli.main import main

    checkpoint = Path(__file__).resolve().parents[1] / "results" / "checkpoints" / "default.weights.pt"
    out = tmp_path / "calibration"
    assert main(["study", "calibrate", "--checkpoint", str(checkpoint), "--selection", "val_seen", "--first", "6",
                 "--thresholds", "0", "0.99", "--switch", "max_explorations=1", "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    never, always = result["grid"]
    assert never["confidence_threshold"] == 0 and never["fired_pct"] == 0
    assert always["explorations_per_episode"] <= 1
    assert result["chosen"] in (0, 0.99) and result["switch"]["max_explorations"] == 1
    # The settings after a relocation are not the calibration's to choose: those saved beside the checkpoint stay.
    saved = load_recovery_settings(checkpoint)
    defaults = RelocationConfig().names()
    assert all(result["switch"][k] == saved.get(k, defaults[k]) for k in RELOCATED_FIELDS)
    assert [r["row"] for r in result["report"]] == ["the planner alone", "chosen"]
    assert result["report"][0]["fired_pct"] == 0 and result["report"][1]["confidence_threshold"] == result["chosen"]
    assert "c_thresh" in (out / "table.md").read_text()
    assert "saved the switch settings" not in capsys.readouterr().out  # a quick look (--episodes) saves nothing
    assert not (tmp_path / "default.settings.json").exists()


def test_switch_settings_on_the_command_line_are_typed_by_their_config(capsys):
    """``--switch KEY=VALUE``: each value as RecoveryConfig or RelocationConfig holds it ("none" is None, a whole
    number given for a float is a float); a wrong key or value is the parser's one line naming the setting."""
    from stratxplore.cli.main import build_parser, parse

    def switch(*settings):
        argv = ["study", "kidnap", "--checkpoint", str(CHECKPOINT)] + (["--switch", *settings] if settings else [])
        return dict(parse(build_parser(), argv).built.agents.switch)

    assert switch() == {}
    assert switch("relocated_threshold=none", "relocated_stop_threshold=0.1") == {
        "relocated_threshold": None, "relocated_stop_threshold": 0.1}
    assert switch("relocated_explores=false") == {"relocated_explores": False}
    both = switch("relocated_return_steps=2", "relocated_return_threshold=1", "confidence_threshold=0")
    assert both == {"relocated_return_steps": 2, "relocated_return_threshold": 1.0, "confidence_threshold": 0.0}
    assert all(type(both[k]) is float for k in ("relocated_return_threshold", "confidence_threshold"))
    assert switch("max_explorations=none", "frontier_choice=nearest") == {"max_explorations": None,
                                                                          "frontier_choice": "nearest"}
    for bad, words in (("relocated_threshold=half", "relocated_threshold must be a number or null, got 'half'"),
                       ("confidence_threshold=1.5", "confidence_threshold must be in [0, 1], got 1.5"),
                       ("cooldown=1.5", "cooldown must be a whole number"),
                       ("frontier_choice=best", "frontier_choice must be one of"),
                       ("threshold=0.5", "must be KEY=VALUE with KEY one of switch, confidence_threshold,"),
                       ("confidence_threshold", "must be KEY=VALUE")):
        with pytest.raises(SystemExit):
            switch(bad)
        assert f"argument --switch: {words}" in capsys.readouterr().err


def test_a_calibration_saves_its_switch_only_when_chosen_on_the_whole_split_and_not_told_no_save():
    from stratxplore.cli.main import build_parser, parse

    def saves(*flags):
        return parse(build_parser(), ["study", "calibrate", "--checkpoint", str(CHECKPOINT), *flags]).built.saves

    assert saves()
    assert not saves("--no-save")
    assert not saves("--first", "6")


@pytest.mark.slow
def test_the_heuristics_switch_is_chosen_on_val_seen_without_a_checkpoint(tmp_path, capsys):
    from stratxplore.cli.main import main

    out = tmp_path / "heuristic"
    # its calibration read every train house, the held-out ones included: it cannot choose on them
    assert main(["study", "calibrate", "--first", "8", "--out", str(out), "--quiet"]) == 1
    assert "the heuristic is calibrated on train's released houses" in capsys.readouterr().err
    assert main(["study", "calibrate", "--selection", "val_seen", "--first", "8", "--thresholds", "0", "0.4",
                 "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    # 2 candidate sets x 3 choices x 2 budgets x 2 thresholds, less the 6 that never fire (every candidate, 0)
    assert len(result["grid"]) == 18 and result["policy"] == "heuristic" and result["chosen_on"] == "val_seen"
    assert {r["frontier_choice"] for r in result["grid"]} == {"score", "nearest", "confidence"}
    assert set(result["switch"]) == {"switch_candidates", "frontier_choice", "free_routes", "confidence_threshold"}
    assert [r["row"] for r in result["report"]] == ["the policy alone", "chosen"]
    assert all(r["episodes"] == 8 for r in result["grid"] + result["report"])
    assert result["report"][0]["fired_pct"] == 0.0  # the policy alone never explores
    printed = capsys.readouterr().out
    assert "HEURISTIC_SWITCH" in printed and "| val_unseen, chosen |" in (out / "table.md").read_text()


@pytest.mark.slow
def test_calibration_fits_the_learned_frontier_choice_on_train_explorations(tmp_path, capsys, monkeypatch):
    from pathlib import Path

    from stratxplore.cli.main import main
    from stratxplore.experiments import studies
    from stratxplore.recovery.config import LEARNED_FEATURES

    monkeypatch.setattr(studies, "FRONTIER_TRAIN_EPISODES", 24)  # the fit on 3,000 takes minutes
    checkpoint = Path(__file__).resolve().parents[1] / "results" / "checkpoints" / "default.weights.pt"
    out = tmp_path / "calibration"
    assert main(["study", "calibrate", "--checkpoint", str(checkpoint), "--selection", "val_seen", "--first", "6",
                 "--thresholds", "0.5", "--switch", "frontier_choice=learned",
                 "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    scorer = result["frontier_scorer"]
    assert scorer["train"]["decisions"] > 0 and scorer["train_episodes"] == 24
    assert result["switch"]["frontier_choice"] == "learned"
    assert result["switch"]["frontier_weights"] == pytest.approx(scorer["weights"], abs=1e-6)
    assert len(scorer["weights"]) == len(LEARNED_FEATURES)
    # The fit picks the frontier closest to the goal on its own decisions at least as often as the paper's S does.
    assert scorer["train"]["learned"]["picks_closest"] >= scorer["train"]["score"]["picks_closest"]
    assert "frontier scorer: picks the frontier closest to the goal" in capsys.readouterr().out
    assert "The learned frontier choice" in (out / "table.md").read_text()


@pytest.mark.slow
def test_calibration_on_r4r_reads_r4r_episodes(tmp_path):
    from pathlib import Path

    from stratxplore.cli.main import main

    checkpoint = Path(__file__).resolve().parents[1] / "results" / "checkpoints" / "default.weights.pt"
    out = tmp_path / "calibration"
    assert main(["study", "calibrate", "--dataset", "r4r", "--checkpoint", str(checkpoint), "--selection", "val_seen",
                 "--first", "3", "--unseen-episodes", "2", "--thresholds", "0", "--max-steps", "6",
                 "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["dataset"] == "r4r" and result["unseen_episodes"] == 2 and result["max_steps"] == 6
    assert [r["episodes"] for r in result["grid"] + result["report"]] == [3, 2, 2]
    assert "Chosen on R4R val_seen" in (out / "table.md").read_text()


@pytest.mark.slow
def test_calibration_with_the_stop_rule_reports_it_on_every_row(tmp_path):
    from pathlib import Path

    from stratxplore.cli.main import main

    checkpoint = Path(__file__).resolve().parents[1] / "results" / "checkpoints" / "default.weights.pt"
    out = tmp_path / "calibration"
    assert main(["study", "calibrate", "--checkpoint", str(checkpoint), "--selection", "val_seen", "--first", "4",
                 "--unseen-episodes", "2", "--thresholds", "0.3", "--stop-thresholds", "0.05", "--max-steps", "6",
                 "--switch", "switch_candidates=unvisited", "--out", str(out), "--quiet"]) == 0
    result = json.loads((out / "result.json").read_text())
    assert [(r["confidence_threshold"], r["stop_threshold"]) for r in result["grid"]] == [(0.3, None), (0.3, 0.05)]
    alone, chosen = result["report"]
    assert alone["stop_threshold"] is None and alone["fired_pct"] == 0
    assert chosen["stop_threshold"] == result["chosen_stop"] == result["switch"]["stop_threshold"]
    table = (out / "table.md").read_text()
    assert "| c_thresh | stop at |" in table and "(2 switches; " in table
    assert f"| val_unseen, chosen | {result['chosen']} | {'off' if chosen['stop_threshold'] is None else '0.05'} |" \
        in table


@pytest.mark.slow
def test_threshold_zero_is_the_planner_alone(source, graphs, val_seen):
    """c_thresh = 0 never fires: the wrapped planner walks exactly as the planner does."""
    from stratxplore.agents.factory import AgentFactory, AgentOptions
    from stratxplore.agents.policy import PolicyAgent
    from stratxplore.agents.recovery_agent import RecoveryAgent

    factory = AgentFactory(source, graphs, AgentOptions(embedding="glove"))
    policy = factory.make("heuristic").policy
    alone = run_agent(PolicyAgent(policy), val_seen[:12], graphs, max_steps=10, progress=False)
    wrapped = run_agent(RecoveryAgent(policy, factory.observations(), RecoveryConfig(confidence_threshold=0.0)),
                        val_seen[:12], graphs, max_steps=10, progress=False)
    assert all(w.pop("recovery") == [] for w in wrapped)  # the wrapper logs its (no) explorations
    assert wrapped == alone


# Upper bounds and ablations.
@pytest.mark.slow
def test_true_confidence_marks_the_way_on(val_seen, graphs, source):
    from stratxplore.agents.factory import AgentFactory, AgentOptions
    from stratxplore.env import BatchEnv
    from stratxplore.experiments.ablations import TrueConfidence

    policy = TrueConfidence(AgentFactory(source, graphs, AgentOptions(embedding="glove")).make("heuristic").policy,
                            graphs)
    episodes = val_seen[:8]
    obs = BatchEnv(graphs).reset(episodes)
    policy.reset(obs)
    for o, out in zip(obs, policy.evaluate(obs)):
        truth = dict(zip([c.viewpoint_id for c in o.candidates], out.confidences))
        assert truth[o.episode.path[1]] == 1.0  # the reference's next node is on course
        graph = graphs[o.scan]
        far = [v for v, c in truth.items() if graph.distances[graph.node(v), [graph.node(p) for p in o.episode.path]
                                                              ].min() > 3]
        assert all(truth[v] == 0.0 for v in far)


@pytest.mark.slow
def test_ablations_on_a_few_real_episodes(val_seen, graphs, source):
    from stratxplore.agents.factory import AgentFactory, AgentOptions
    from stratxplore.experiments.ablations import ablations, ablations_markdown, run_ablations

    factory = AgentFactory(source, graphs, AgentOptions(embedding="glove"))
    rows = run_ablations(factory.make("heuristic").policy, factory.observations(), RecoveryConfig(), val_seen[:6],
                         graphs, max_steps=8, progress=False)
    by_name = {r["name"]: r for r in rows}
    assert len(rows) == len(ablations(RecoveryConfig()))
    never = by_name["never (the policy alone)"]
    assert never["fired_pct"] == 0 and never["helped"] == never["hurt"] == 0
    assert by_name["ground-truth confidence"]["auc"] == 1.0
    # Rows with the paper's settings are one run: the same figures.
    same = ("own confidence (c_thresh 0.5)", "gamma 0.1", "novelty gate 2.0", "S_act gate 0.5", "cap None", "paper")
    figures = [{k: v for k, v in by_name[n].items() if k not in ("name", "group")} for n in same]
    assert all(f == figures[0] for f in figures)
    assert by_name["cap 1"]["explorations_per_episode"] <= 1
    assert "| switch | never (the policy alone) |" in ablations_markdown({"heuristic": {"val_seen": rows}},
                                                                        {"val_seen": 6})
    never = ablations(RecoveryConfig(switch_candidates="unvisited", confidence_threshold=0.2))[0]
    assert never.config.switch_candidates == "all" and never.config.confidence_threshold == 0.0


def test_other_frontier_choices_pick_among_the_same_frontiers():
    def explore(config, oracle=None):
        """a sees b (1 m), c (4 m) and e (2 m); the agent walks a -> b -> d; at d nobody is confident."""
        module = RecoveryModule(np.zeros((0, 2)), 2, config, oracle)
        module.step(StepInput("a", ["b", "c", "e"], [0.3, 0.6, 0.1], [0.9, 0.9, 0.9], lengths=[1.0, 4.0, 2.0]))
        module.step(StepInput("b", ["a", "d"], [0.5, 0.5], [0.9, 0.9], lengths=[1.0, 1.0]))
        return module.step(StepInput("d", ["b"], [1.0], [0.1], lengths=[1.0]))

    best = explore(RecoveryConfig())
    assert best.selection.target == "c" and best.route == ["b", "a", "c"]  # the largest S_act
    nearest = explore(RecoveryConfig(frontier_choice="nearest"))
    assert nearest.selection.target == "e" and nearest.route == ["b", "a", "e"]  # 4 m against 6 m
    seen = []
    chosen = explore(RecoveryConfig(), oracle=lambda frontiers: seen.append(frontiers) or frontiers[-1])
    assert seen == [["c", "e"]] and chosen.selection.target == "e" and chosen.route[-1] == "e"
    randoms = [explore(RecoveryConfig(frontier_choice="random", seed=s)).selection.target for s in range(12)]
    assert set(randoms) == {"c", "e"}
    assert randoms == [explore(RecoveryConfig(frontier_choice="random", seed=s)).selection.target for s in range(12)]


def test_the_confidence_choice_takes_the_frontier_the_planner_was_surest_of_when_it_last_saw_it():
    def explore(config, confidences_at_b):
        """a sees b, c, e; from b the agent sees c again (a second S_conf for it); at d nobody is confident."""
        module = RecoveryModule(np.zeros((0, 2)), 2, config)
        module.step(StepInput("a", ["b", "c", "e"], [0.3, 0.6, 0.1], [0.9, 0.3, 0.7], lengths=[1.0, 4.0, 2.0]))
        module.step(StepInput("b", ["a", "c", "d"], [0.2, 0.4, 0.4], [0.9, confidences_at_b, 0.9],
                              lengths=[1.0, 3.0, 1.0]))
        return module.step(StepInput("d", ["b"], [1.0], [0.1], lengths=[1.0]))

    config = RecoveryConfig(frontier_choice="confidence")
    first = explore(config, 0.2)
    assert first.selection.target == "e" and first.route == ["b", "a", "e"]  # 0.7 against c's latest 0.2
    again = explore(config, 0.8)
    assert again.selection.target == "c" and again.route == ["b", "c"]  # c's latest S_conf is now the highest
    assert explore(RecoveryConfig(), 0.2).selection.target == "c"  # the paper's S picks by the action scores
    with pytest.raises(ValueError, match="frontier_choice"):
        RecoveryConfig(frontier_choice="best")


def test_the_planner_choice_takes_the_frontier_the_whole_graph_planner_scores_highest_now():
    def explore(config, now):
        """a sees b, c, e; the agent walks a -> b -> d; at d nobody is confident and the planner scores its map."""
        module = RecoveryModule(np.zeros((0, 2)), 2, config)
        module.step(StepInput("a", ["b", "c", "e"], [0.3, 0.6, 0.1], [0.9, 0.9, 0.9], lengths=[1.0, 4.0, 2.0]))
        module.step(StepInput("b", ["a", "d"], [0.5, 0.5], [0.9, 0.9], lengths=[1.0, 1.0]))
        return module.step(StepInput("d", ["b"], [1.0], [0.1], lengths=[1.0], frontier_scores=now))

    planner = RecoveryConfig(frontier_choice="planner")
    chosen = explore(planner, {"a": 0.1, "b": 0.2, "c": 0.1, "e": 0.3, "d": 0.3})
    assert chosen.selection.target == "e" and chosen.route == ["b", "a", "e"]  # S_act alone would pick c
    assert explore(RecoveryConfig(), {"e": 0.9}).selection.target == "c"  # the paper's S ignores these scores
    assert explore(planner, {"e": 0.2, "c": 0.2}).selection.target == "c"  # a tie: the scores' order
    assert explore(planner, {"c": 0.4}).selection.target == "c"  # a frontier the planner does not score counts 0
    with pytest.raises(ValueError, match="scores its whole map"):
        explore(planner, None)


def test_calibration_chooses_by_sr_among_thresholds_within_the_spl_tolerance(monkeypatch):
    from stratxplore.experiments import recovery_study

    # SPL of the planner alone 35; c 0.5 has the best SR but loses 12 SPL, c 0.2 loses 0.5, c 0.3 loses 3.
    metrics = {0.0: (38.9, 35.0), 0.2: (40.7, 34.5), 0.3: (40.7, 32.0), 0.5: (41.4, 23.0)}

    def fake_run(policy, observations, config, episodes, graphs, max_steps, progress, learned=None):
        sr, spl = metrics[config.confidence_threshold]  # the planner alone runs at 0 with every candidate tested
        return {"sr": sr, "spl": spl, "fired_pct": 0.0, "explorations_per_episode": 0.0}

    monkeypatch.setattr(recovery_study, "wrapped_run", fake_run)
    config = RecoveryConfig(switch_candidates="unvisited")
    calibrate = recovery_study.calibrate_threshold
    assert calibrate(None, None, config, [], {}, (0.2, 0.3, 0.5))["chosen"] == 0.2
    wide = calibrate(None, None, config, [], {}, (0.2, 0.3, 0.5), spl_tolerance=5)
    assert wide["chosen"] == 0.2  # 0.2 and 0.3 tie on SR; the higher SPL wins
    assert calibrate(None, None, config, [], {}, (0.2, 0.3, 0.5), spl_tolerance=None)["chosen"] == 0.5
    assert calibrate(None, None, config, [], {}, (0.3, 0.5), spl_tolerance=1)["chosen"] == 0.3  # none close: best SPL
    assert "at most 2 below the planner alone's" in calibrate(None, None, config, [], {}, (0.2,))["by"]
    assert not calibrate(None, None, config, [], {}, (0.2,))["off"]
    metrics[0.0] = (42.0, 35.0)  # the planner alone beats every threshold on SR: the switch is turned off
    for tolerance in (2.0, None):
        off = calibrate(None, None, config, [], {}, (0.2, 0.3, 0.5), spl_tolerance=tolerance)
        assert off["off"] and off["chosen"] == 0.0 and off["alone"]["sr"] == 42.0


def test_calibration_crossed_with_the_stop_rule_chooses_a_pair_and_prefers_the_rule_off(monkeypatch):
    from stratxplore.experiments import recovery_study

    # (c_thresh, stop_threshold) -> (SR, SPL); the planner alone (c 0, every candidate) 40 / 35.
    metrics = {(0.0, None): (40.0, 35.0), (0.2, None): (41.0, 35.0), (0.2, 0.05): (41.0, 35.0),
               (0.2, 0.1): (41.0, 34.0), (0.3, None): (41.5, 32.0), (0.3, 0.05): (43.0, 34.5), (0.3, 0.1): (43.0, 34.5)}

    def fake_run(policy, observations, config, episodes, graphs, max_steps, progress, learned=None):
        never = config.confidence_threshold == 0 and config.switch_candidates == "all"  # the planner alone
        sr, spl = metrics[(0.0, None) if never else (config.confidence_threshold, config.stop_threshold)]
        return {"sr": sr, "spl": spl, "tl": 0.0, "ne": 0.0, "ndtw": 0.0, "fired_pct": 0.0,
                "explorations_per_episode": 0.0}

    monkeypatch.setattr(recovery_study, "wrapped_run", fake_run)
    config = RecoveryConfig(switch_candidates="unvisited")
    calibrate = recovery_study.calibrate_threshold
    result = calibrate(None, None, config, [], {}, (0.3, 0.2), spl_tolerance=1, stops=(0.1, 0.05))
    assert [(r["confidence_threshold"], r["stop_threshold"]) for r in result["grid"]] == [
        (0.2, None), (0.2, 0.05), (0.2, 0.1), (0.3, None), (0.3, 0.05), (0.3, 0.1)]
    assert (result["chosen"], result["chosen_stop"]) == (0.3, 0.05)  # 0.3 without the rule loses 3 SPL; 0.05 < 0.1
    assert "then the stop rule off, then the lower stop probability" in result["by"]
    metrics[0.3, 0.05] = metrics[0.3, 0.1] = (41.0, 35.0)  # equal to 0.2 alone: the lower threshold, the rule off
    assert calibrate(None, None, config, [], {}, (0.2, 0.3), stops=(0.05, 0.1))["chosen_stop"] is None
    without = calibrate(None, None, replace(config, stop_threshold=0.05), [], {}, (0.2, 0.3))
    assert "stop_threshold" not in without["grid"][0] and without["chosen_stop"] == 0.05  # the config's rule kept
    metrics[0.0, None] = (45.0, 35.0)  # the planner alone wins: off, and no stop rule
    off = calibrate(None, None, config, [], {}, (0.2, 0.3), stops=(0.05,))
    assert off["off"] and (off["chosen"], off["chosen_stop"]) == (0.0, None)
    table = recovery_study.calibration_markdown({**result, "dataset": "r2r", "chosen_on": "heldout",
                                                 "reported_on": "val_unseen", "unseen_episodes": 9, "switch": {},
                                                 "report": []})
    assert "(6 switches; " in table and "`c_thresh = 0.3`, the stop rule 0.05." in table
    assert "| heldout | 0.2 | off | 0.00 |" in table and "| heldout | 0.3 | 0.05 | 0.00 |" in table
    assert "| heldout, the planner alone | 0.0 | off |" in table


def test_a_switch_calibration_over_several_fields_chooses_a_row_and_keeps_its_order(monkeypatch):
    from stratxplore.experiments import recovery_study

    def fake_run(policy, observations, config, episodes, graphs, max_steps, progress, learned=None):
        # unvisited + nearest is best on SR; at equal SR and SPL the earlier row (the charged route) wins
        sr = {("all", "score"): 20.0, ("unvisited", "score"): 22.0, ("unvisited", "nearest"): 23.0}.get(
            (config.switch_candidates, config.frontier_choice), 21.0)
        return {"sr": sr if config.confidence_threshold < 0.5 else 10.0, "spl": 19.0, "fired_pct": 1.0,
                "explorations_per_episode": 0.1}

    monkeypatch.setattr(recovery_study, "wrapped_run", fake_run)
    rows = recovery_study.heuristic_switch_grid(RecoveryConfig(), (0.0, 0.5))
    assert len(rows) == 18 and all(config == replace(RecoveryConfig(), **label) for label, config in rows)
    assert not any(label["switch_candidates"] == "all" and label["confidence_threshold"] == 0 for label, _ in rows)
    result = recovery_study.calibrate_switch(None, None, rows, [], {})
    assert rows[result["chosen"]][0] == {"switch_candidates": "unvisited", "frontier_choice": "nearest",
                                         "free_routes": False, "confidence_threshold": 0.0}
    assert not result["off"] and result["alone"]["sr"] == 20.0  # alone: the paper's switch at 0, run apart
    monkeypatch.setattr(recovery_study, "wrapped_run", lambda *a: {"sr": 30.0 if a[2].confidence_threshold == 0 and
                                                                   a[2].switch_candidates == "all" else 25.0,
                                                                   "spl": 19.0, "fired_pct": 0.0,
                                                                   "explorations_per_episode": 0.0})
    assert recovery_study.calibrate_switch(None, None, rows, [], {})["off"]


def test_the_ground_truth_bounds_do_not_hang_on_the_saved_threshold():
    """With the saved c_thresh 0 the ground-truth rows could never fire (no 0/1 truth is below 0) and equalled the
    own-confidence rows: they read the truth at 0.5 whatever the base."""
    from stratxplore.experiments.ablations import ablations

    for base in (RecoveryConfig(confidence_threshold=0.0, switch_candidates="unvisited"), RecoveryConfig(),
                 RecoveryConfig(switch="learned", gain_threshold=0.1)):
        rows = {r.name: r for r in ablations(base, learned=_learned(replace(base, switch="learned")))}
        for name in ("ground-truth confidence", "ground-truth confidence and ideal frontier"):
            assert rows[name].true_confidence and rows[name].config.confidence_threshold == 0.5
            assert rows[name].config.switch == "threshold"
        assert rows["own confidence (c_thresh 0.5)"].config.switch == "threshold"
        assert rows["learned switch (gain above 0.1)" if base.switch == "learned" else
                    "learned switch (gain above 0)"].config.switch == "learned"
    assert "learned switch and ideal frontier" not in {r.name for r in ablations(RecoveryConfig())}


def test_the_ablations_around_a_stop_rule_name_it_and_the_bounds_do_not_read_it():
    from stratxplore.experiments.ablations import ablations

    base = RecoveryConfig(confidence_threshold=0.2, switch_candidates="unvisited", stop_threshold=0.05)
    rows = {r.name: r for r in ablations(base)}
    assert rows["own confidence (c_thresh 0.2, stop at 0.05)"].config == base
    assert rows["own confidence (c_thresh 0.5, stop at 0.05)"].config.stop_threshold == 0.05
    assert rows["without the stop rule"].config == replace(base, stop_threshold=None)
    for name in ("ground-truth confidence", "ground-truth confidence and ideal frontier", "always (c_thresh 1)"):
        assert rows[name].config.stop_threshold is None  # explores where the truth (or c_thresh 1) says so
    assert rows["ideal frontier (closest to the goal)"].config.stop_threshold == 0.05  # around the base
    assert "without the stop rule" not in {r.name for r in ablations(replace(base, stop_threshold=None))}
    # A learned switch chosen with its own stop rule (study switch --stop-thresholds) names it too.
    learned = RecoveryConfig(switch="learned", gain_threshold=0.06, stop_threshold=0.1)
    rows = {r.name: r for r in ablations(base, learned=_learned(learned))}
    assert rows["learned switch (gain above 0.06, stop at 0.1)"].config == learned


def _learned(config: RecoveryConfig, frontier_weights=None):
    from stratxplore.experiments.ablations import Learned
    from stratxplore.recovery.learned_switch import LearnedSwitch
    from stratxplore.recovery.switch_features import FEATURES

    n = len(FEATURES)
    return Learned(LearnedSwitch("linear", 0.0, mean=np.zeros(n), scale=np.ones(n), weights=np.zeros(n)), config,
                   frontier_weights)


def test_the_learned_rows_run_at_the_learned_switchs_own_settings():
    """A learned switch kept beside the paper's one runs at the settings it was chosen at, not the paper's; the
    frontier choice learned from forks is a row around the settings in use."""
    from stratxplore.experiments.ablations import ablations

    paper = RecoveryConfig(confidence_threshold=0.1, switch_candidates="unvisited")
    own = replace(paper, switch="learned", gain_threshold=0.09, max_explorations=2)
    weights = tuple(float(i) for i in range(len(LEARNED_FEATURES)))
    rows = {r.name: r for r in ablations(paper, learned=_learned(own, weights))}
    assert rows["learned switch (gain above 0.09)"].config == own
    ideal = rows["learned switch and ideal frontier"]
    assert ideal.config == own and ideal.ideal_frontier
    frontier = rows["learned frontier choice (from forks to the top frontiers)"].config
    assert frontier == replace(paper, frontier_choice="learned", frontier_weights=weights)
    assert "learned frontier choice (from forks to the top frontiers)" not in {
        r.name for r in ablations(paper, learned=_learned(own))}


def test_the_ablation_groups_are_the_studys_choices():
    import typing

    from stratxplore.experiments.ablations import GROUPS, ablations
    from stratxplore.experiments.studies import AblationGroup

    assert typing.get_args(AblationGroup) == GROUPS
    assert {r.group for r in ablations(RecoveryConfig(), whole_map=True,
                                       learned=_learned(RecoveryConfig(switch="learned")))} == set(GROUPS)
