"""The way back after a relocation (``RelocationConfig.return_steps``, not the paper's): the straight-line
step, and the switch walking home by its known route, or toward it until it knows one, on hand-made graphs."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stratxplore.recovery import RecoveryConfig, RecoveryModule, Relocation, RelocationConfig, StepInput
from stratxplore.recovery.relocation import step_toward

POINTS = {"a0": (0, 0, 0), "a1": (1, 0, 0), "a2": (2, 0, 0), "x": (2, 4, 0), "y": (2, 3, 0), "z": (3, 5, 0),
          "w": (1, 2, 0), "up": (2, 1, 3)}


def test_the_step_toward_a_point_takes_the_nearest_candidate_not_avoided():
    assert step_toward(["z", "y"], POINTS, POINTS["a2"]) == "y"
    assert step_toward(["z", "y"], POINTS, POINTS["a2"], avoid={"y"}) == "z"
    assert step_toward(["up", "w"], POINTS, POINTS["a2"]) == "w"  # a floor away is far (3-D distance)
    assert step_toward(["y", "unseen"], POINTS, POINTS["a2"], avoid={"y"}) is None  # no point known: not a step
    assert step_toward([], POINTS, POINTS["a2"]) is None


@settings(max_examples=50, deadline=None)
@given(st.lists(st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(-3, 3)), min_size=1, max_size=6),
       st.tuples(st.floats(-10, 10), st.floats(-10, 10), st.floats(-3, 3)))
def test_no_candidate_is_nearer_to_the_target_than_the_step(points, target):
    names = [f"c{i}" for i in range(len(points))]
    chosen = step_toward(names, dict(zip(names, points)), target)
    nearest = min(np.linalg.norm(np.subtract(p, target)) for p in points)
    assert np.linalg.norm(np.subtract(points[names.index(chosen)], target)) == nearest


def step(module, node, candidates, confidence=0.3, **kw):
    return module.step(StepInput(node, candidates, [1.0] * len(candidates), [confidence] * len(candidates),
                                 candidate_points=[POINTS.get(c, (9, 9, 9)) for c in candidates], **kw))


def walked_to_a2(config, relocation):
    """A module that walked a0 -> a1 -> a2 (each step offering the next node and a side frontier s_t)."""
    module = Relocation(RecoveryModule(np.zeros((0, 2)), 2, config), relocation)
    for t, nxt in enumerate(["a1", "a2"]):
        step(module, f"a{t}", [nxt, f"s{t}"], confidence=0.9)
    return module


def test_relocated_where_the_map_holds_a_route_back_it_walks_that_route_and_forgets_the_relocation():
    module = walked_to_a2(RecoveryConfig(confidence_threshold=0.2), RelocationConfig(threshold=1.0, return_steps=1))
    step(module, "a2", ["a1", "s2"], confidence=0.9)  # at a2, where the next move should have taken it
    decision = step(module, "s0", ["a0"], expected="a2")  # landed on a known frontier
    assert decision.returns and decision.route == ["a0", "a1", "a2"] and not decision.explore
    # Back at a2 the relocation is forgotten: c_thresh is still 0.2, not the relocated 1.0.
    assert not step(module, "a2", ["a1", "s9"], confidence=0.3).explore and not module.relocated


def test_cut_off_it_moves_toward_home_until_it_knows_a_route_then_walks_it():
    module = walked_to_a2(RecoveryConfig(confidence_threshold=0.0), RelocationConfig(return_steps=2))
    first = step(module, "x", ["z", "y"], expected="a2")  # nothing known around x
    assert first.returns and first.route == ["y"]  # y is nearer to a2 than z
    second = step(module, "y", ["x", "a2"])  # from y, a2 is a candidate: the known route
    assert second.returns and second.route == ["a2"] and module.home is None and not module.relocated


def test_out_of_moves_it_gives_up_and_reads_its_settings_after_a_relocation():
    module = walked_to_a2(RecoveryConfig(confidence_threshold=0.0), RelocationConfig(threshold=1.0, return_steps=1))
    assert step(module, "x", ["z", "y"], expected="a2").route == ["y"]
    lost = step(module, "y", ["x", "w"])  # one move spent, still cut off: lost, and it knows
    assert not lost.returns and lost.explore and module.relocated and module.module.config.confidence_threshold == 1.0


def test_without_return_steps_a_relocation_is_handled_as_before():
    module = walked_to_a2(RecoveryConfig(confidence_threshold=0.0), RelocationConfig(threshold=1.0))
    decision = step(module, "s0", ["a0"], expected="a2")
    assert not decision.returns and module.relocated
    with pytest.raises(ValueError, match="relocated_return_steps"):
        RelocationConfig(return_steps=-1)


def test_with_a_return_threshold_it_keeps_a_landing_it_is_sure_of():
    config = RecoveryConfig(confidence_threshold=0.0)
    relocation = RelocationConfig(return_steps=1, return_threshold=0.5)
    sure = walked_to_a2(config, relocation)
    decision = step(sure, "s0", ["a0"], confidence=0.9, expected="a2")
    assert not decision.returns and sure.relocated and sure.home is None
    unsure = walked_to_a2(config, relocation)
    assert step(unsure, "s0", ["a0"], confidence=0.3, expected="a2").route == ["a0", "a1", "a2"]
    with pytest.raises(ValueError, match="relocated_return_threshold"):
        RelocationConfig(return_threshold=1.5)


def test_a_step_is_relocated_when_it_stands_elsewhere_than_its_last_move_aimed():
    assert StepInput("x", [], [], [], expected="a2").relocated
    assert not StepInput("a2", [], [], [], expected="a2").relocated
    assert not StepInput("x", [], [], []).relocated  # nothing expected yet: the first step


def test_the_wrapper_with_nothing_to_do_on_a_relocation_decides_as_the_paper_s_switch():
    inputs = [("a0", ["a1", "s0"], None), ("a1", ["a2", "s1"], None), ("x", ["y", "z"], "a2"), ("y", ["a2"], "z")]
    for threshold in (0.2, 0.5):
        plain = RecoveryModule(np.zeros((0, 2)), 2, RecoveryConfig(confidence_threshold=threshold))
        wrapped = Relocation(RecoveryModule(np.zeros((0, 2)), 2, RecoveryConfig(confidence_threshold=threshold)),
                             RelocationConfig())
        assert not RelocationConfig().acts and RelocationConfig(explores=False).acts
        for node, candidates, expected in inputs:
            assert step(plain, node, candidates, expected=expected) == step(wrapped, node, candidates,
                                                                            expected=expected)
