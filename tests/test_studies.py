"""The planner and confidence studies: their pure parts, and the commands on a few real episodes."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stratxplore.agents.compass import opening
from stratxplore.agents.mirror import swap_left_right
from stratxplore.cli.main import main
from stratxplore.experiments.confidence_study import confidence_study, off_course_f1, reliability, roc_auc
from stratxplore.experiments.planner_study import direction
from stratxplore.experiments.step_log import Step

CHECKPOINT = Path(__file__).resolve().parents[1] / "results" / "checkpoints" / "default.weights.pt"


@given(st.lists(st.tuples(st.sampled_from([0.1, 0.3, 0.5, 0.7, 0.9]), st.booleans()), min_size=2, max_size=30))
def test_roc_auc_is_the_share_of_correctly_ordered_pairs(pairs):
    scores = np.array([s for s, _ in pairs])
    positive = np.array([p for _, p in pairs])
    pos, neg = scores[positive], scores[~positive]
    auc = roc_auc(scores, positive)
    if not len(pos) or not len(neg):
        assert math.isnan(auc)
        return
    brute = np.mean([1.0 if p > n else 0.5 if p == n else 0.0 for p in pos for n in neg])
    assert auc == brute or abs(auc - brute) < 1e-12


def test_reliability_and_f1_on_hand_counted_steps():
    scores = np.array([0.05, 0.15, 0.95, 0.92, 0.55])
    on = np.array([False, False, True, False, True])
    rows = reliability(scores, on)
    assert [r["steps"] for r in rows] == [1, 1, 0, 0, 0, 1, 0, 0, 0, 2]
    assert rows[9]["on_course"] == 0.5 and rows[0]["mean_confidence"] == 0.05
    # Below 0.5: flags the two off-course steps at 0.05 and 0.15, misses the one at 0.92.
    assert off_course_f1(scores, ~on, 0.5) == 2 * 2 / (2 + 3)
    steps = [Step("a", k, 5.0 if not o else 0.0, s, False) for k, (s, o) in enumerate(zip(scores, on))]
    result = confidence_study(steps)
    assert result["steps"] == 5 and result["off_course_share"] == 0.6
    assert result["auc_on_course"] == round(roc_auc(scores, on), 4) == 0.8333  # 5 of 6 pairs ordered


def test_swapping_sides_and_directions():
    assert swap_left_right("Turn left, then Right at the left door.") == "Turn right, then Left at the right door."
    assert swap_left_right("go leftover bright") == "go leftover bright"
    assert direction(1, 0) == "ahead" and direction(-1, 0) == "behind"
    assert direction(0, 1) == "side" and direction(0, -1) == "side"
    assert direction(math.cos(0.7), math.sin(0.7)) == "ahead" and direction(math.cos(2.5), math.sin(2.5)) == "behind"


def test_an_instructions_opening_names_its_first_move():
    assert opening("Turn around and walk out of the bedroom.") == "turn around"
    assert opening("  turn to your left at the sink") == "turn left"
    assert opening("Go right past the couch.") == "turn right"
    assert opening("Walk straight down the hall.") == "straight"
    assert opening("Exit the room, then turn around.") == "other"  # only the opening words count
    assert opening("Turn leftover pizza") == "other"


def test_the_compass_takes_the_candidate_nearest_the_named_turn_and_each_branch_its_own_best():
    import math

    import torch

    from stratxplore.agents.compass import COMPASS, compass_choice
    from stratxplore.experiments.planner_study import branch_choices

    headings = torch.tensor([0.3, 1.4, -1.7, 3.0])  # ahead, right, left, behind (radians, clockwise positive)
    angles = torch.stack([headings.cos(), headings.sin()], 1)
    assert [compass_choice(angles, COMPASS[name]) for name in ("straight", "turn right", "turn left",
                                                                 "turn around")] == [1, 2, 3, 4]
    assert compass_choice(angles, -math.pi) == 4  # -180 degrees is behind too
    out = {"global_logits": torch.tensor([[0.0, 1.0, float("-inf")], [2.0, 1.0, 0.0]]),  # node 2 of row 0 not allowed
           "local_logits": torch.tensor([[0.0, 2.0, 1.0], [3.0, 0.0, float("-inf")]])}
    assert branch_choices(out) == {"global": [1, 0], "local": [1, 0]}


def test_the_planner_study_of_the_train_split_reports_its_states_once():
    from stratxplore.experiments.planner_study import planner_study, planner_summary

    def state(correct):
        return {"step": 0, "direction": "ahead", "correct": correct, "p_target": 0.5, "p_swapped": None,
                "opening": "other", "target_view_objects": None, "global_correct": correct, "local_correct": correct,
                "compass_correct": None, "blind_correct": not correct,
                "averaged_correct": correct}

    split_states = [state(True), state(True), state(False)]  # the split's own states: 2 of 3
    result = planner_study(split_states, [state(False)], [Step("a", 0, 0.0, 0.5, True)], "train")
    assert result["teacher_forced_accuracy"] == {"train": {"states": 3, "accuracy": 0.6667}}
    assert result["first_step_without_views"] == result["first_step_by_opening"]["other"]["without_views"] == 0.3333
    assert result["first_step_averaged"] == 0.6667
    assert planner_summary(result, "train").count("train 0.6667 (3 states)") == 1


@pytest.mark.slow
def test_study_commands_on_a_few_real_episodes(tmp_path, capsys):
    out = tmp_path / "planner"
    assert main(["study", "planner", "--checkpoint", str(CHECKPOINT), "--split", "val_seen", "--episodes", "6",
                 "--train-episodes", "3", "--out", str(out), "--quiet"]) == 0
    assert "teacher-forced step accuracy" in capsys.readouterr().out
    assert "teacher-forced step accuracy" in (out / "table.md").read_text()
    planner = json.loads((out / "result.json").read_text())
    tf = planner["teacher_forced_accuracy"]
    assert tf["val_seen"]["states"] >= 6 * 4 and tf["train"]["states"] >= 3 * 4  # R2R paths have 4+ moves
    assert sum(v["states"] for v in planner["by_direction"].values()) == tf["val_seen"]["states"]
    assert planner["by_direction"]["stop"]["states"] == 6 and planner["first_step"]["states"] == 6
    assert sum(planner["decisions_per_episode"].values()) == 6
    assert sum(v["states"] for v in planner["first_step_by_opening"].values()) == 6
    assert sum(v["states"] for v in planner["first_step_by_view"].values()) == 6  # a first move is to a neighbour
    assert all(0 <= v <= 1 for v in planner["first_step_by_branch"].values())
    assert planner["first_step_by_opening"]["other"]["compass"] is None  # no turn named, no compass
    assert 0 <= planner["first_step_without_views"] <= 1 and 0 <= planner["first_step_averaged"] <= 1
    assert 0 <= planner["left_right_swap"]["states"] <= planner["by_direction"]["side"]["states"]
    assert main(["study", "planner", "--checkpoint", str(CHECKPOINT), "--split", "val_seen", "--episodes", "6",
                 "--train-episodes", "3", "--max-steps", "1", "--planner", "mirror_ensemble=true", "--out",
                 str(out), "--quiet"]) == 0
    assert json.loads((out / "result.json").read_text())["first_step"]["states"] == 6

    out = tmp_path / "confidence"
    assert main(["study", "confidence", "--checkpoint", str(CHECKPOINT), "--split", "val_seen", "--episodes", "6",
                 "--out", str(out), "--quiet"]) == 0
    confidence, png = json.loads((out / "result.json").read_text()), out / "reliability.png"
    auc = confidence["auc_on_course"]
    assert confidence["steps"] >= 6 and (auc is None or 0 <= auc <= 1)
    assert sum(r["steps"] for r in confidence["reliability"]) == confidence["steps"]
    assert png.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_an_overwhelming_opening_prior_makes_the_first_move_the_compasss(source, graphs, val_seen):
    """On real episodes whose opening names a move, the committed planner with a prior far larger than its own
    scores takes the compass's candidate at the first step, and it takes its own choice where the prior is 0."""
    import torch

    from stratxplore.agents.compass import COMPASS, compass_choice
    from stratxplore.agents.neural import NeuralPolicy
    from stratxplore.env.batch import BatchEnv

    named = [e for e in val_seen if opening(e.instruction) in COMPASS][:12]
    first = {}
    for beta in (0.0, 1000.0):
        policy = NeuralPolicy.from_checkpoint(CHECKPOINT, source, graphs, opening_prior=beta)
        obs = BatchEnv(graphs).reset(named)
        policy.reset(obs)
        with torch.no_grad():
            batch = policy.inputs(obs)
            first[beta] = policy.forward(batch, [e.instruction for e in named])["logits"].argmax(-1).tolist()
    # the node of the candidate nearest the named heading (compass_choice: a 1-based slot)
    compass = [int(batch["cand_node"][i, compass_choice(batch["local_angle"][i, 1:1 + len(o.candidates)],
                                                        COMPASS[opening(o.episode.instruction)]) - 1])
               for i, o in enumerate(obs)]
    assert first[1000.0] == compass
    assert first[0.0] != compass  # the planner alone is not the compass on these


@pytest.mark.slow
def test_the_right_first_moves_view_is_empty_exactly_where_no_annotated_object_lies_in_it(source, graphs, val_seen):
    from stratxplore.agents.neural import NeuralPolicy
    from stratxplore.data.objects import load_objects
    from stratxplore.env.batch import BatchEnv
    from stratxplore.experiments.planner_study import target_view_objects

    policy = NeuralPolicy.from_checkpoint(CHECKPOINT, source, graphs)
    objects = load_objects(source)
    episodes = val_seen[:40]
    observations = BatchEnv(graphs).reset(episodes)
    policy.reset(observations)
    policy.inputs(observations)  # the agents' maps now hold the start and its neighbours
    seen = []
    for o, ep in zip(observations, episodes):
        graph = graphs[ep.scan]
        k = 1 + policy.maps[o.instr_id].nodes.index(ep.path[1])
        hop = next(h for h in graph.hops[graph.node(ep.start)] if h.target == graph.node(ep.path[1]))
        annotated = any(hop.view in obj.views for obj in objects.get((ep.scan, ep.start), []))
        assert target_view_objects(policy, o, k) is annotated, ep.instr_id
        seen.append(annotated)
        assert target_view_objects(policy, o, 0) is None  # a stop has no view
    assert 0 < sum(seen) < len(seen)  # both kinds occur on real first moves


def test_the_reliability_pictures_title_lies_inside_the_figure():
    """The title names the split and the AUC; on one line it ran past the figure's right edge (cut in the PNG)."""
    from stratxplore.experiments.confidence_study import reliability_figure

    result = {"reliability": [{"mean_confidence": 0.3, "on_course": 0.4, "steps": 5},
                              {"mean_confidence": 0.8, "on_course": 0.9, "steps": 0}], "auc_on_course": 0.7589}
    fig = reliability_figure(result, "Recovery confidence on val_unseen")
    fig.canvas.draw()
    title = fig.axes[0].title
    box = title.get_window_extent(fig.canvas.get_renderer())
    assert "0.7589" in title.get_text() and "val_unseen" in title.get_text()
    assert fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and box.y1 <= fig.bbox.y1
    assert len(fig.axes[0].lines[1].get_xdata()) == 1  # the empty bin is not drawn
