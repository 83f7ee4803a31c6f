import json

import pytest

from stratxplore.data.errors import DataError
from stratxplore.env.tasks import load_task
from stratxplore.eval.evaluate import evaluate, load_predictions


@pytest.fixture(scope="module")
def episodes(source, graphs):
    return load_task("r2r", "val_seen", source, graphs)


def _pred(ep, nodes=None):
    return {"instr_id": ep.instr_id, "trajectory": [[v, 0.0, 0.0] for v in (nodes or ep.path)]}


def test_reference_paths_score_perfectly_and_turns_are_one_node(episodes, graphs):
    ep = episodes[0]
    turning = {"instr_id": ep.instr_id, "trajectory": [[ep.path[0], 0.0, 0.0], [ep.path[0], 0.5, 0.0]]
               + [[v, 0.0, 0.0] for v in ep.path[1:]]}
    report = evaluate([turning], episodes, graphs)
    assert report.per_episode[ep.instr_id]["ndtw"] == pytest.approx(1.0)
    assert report.summary["episodes"] == 1 and len(report.missing) == len(episodes) - 1


@pytest.mark.parametrize("records, message", [
    ({"a": 1}, "expected a JSON list"),
    ([{"instr_id": "1_0"}], "record 0 \\(instr_id 1_0\\): must be an object with 'instr_id' and 'trajectory'"),
    ([{"instr_id": "999999_0", "trajectory": [["x", 0, 0]]}], "record 0 \\(instr_id 999999_0\\): unknown instr_id"),
])
def test_malformed_records(records, message, episodes, graphs):
    with pytest.raises(DataError, match=message):
        evaluate(records, episodes, graphs, where="pred.json")


def test_bad_trajectories_name_the_record(episodes, graphs):
    ep, other = episodes[0], episodes[1]
    cases = [
        ({"instr_id": ep.instr_id, "trajectory": []}, "non-empty list"),
        ({"instr_id": ep.instr_id, "trajectory": [[ep.path[0], "n", 0]]}, "trajectory\\[0\\] must be"),
        ({"instr_id": ep.instr_id, "trajectory": [[ep.path[0], float("nan"), 0]]}, "finite angles"),
        (_pred(ep, [ep.path[0], "deadbeef"]), "trajectory\\[1\\]: 'deadbeef' is not a viewpoint of scan"),
        (_pred(ep, list(ep.path[1:])), "not at the episode's start"),
        (_pred(ep, [ep.path[0], ep.path[-1]]), "jumps from .* to non-adjacent"),
    ]
    for rec, message in cases:
        with pytest.raises(DataError, match=f"pred.json: record 1 \\(instr_id {ep.instr_id}\\): .*{message}"):
            evaluate([_pred(other), rec], episodes, graphs, where="pred.json")


def test_jumps_allowed_on_request_and_counted_geodesically(episodes, graphs):
    ep = episodes[0]
    report = evaluate([_pred(ep, [ep.path[0], ep.path[-1]])], episodes, graphs, allow_jumps=True)
    m = report.per_episode[ep.instr_id]
    assert m["sr"] == 1 and m["spl"] == pytest.approx(1.0)
    assert m["tl"] == pytest.approx(graphs[ep.scan].distance(ep.path[0], ep.path[-1]))


def test_duplicates_missing_and_test_split(episodes, graphs, source):
    with pytest.raises(DataError, match="record 1 \\(instr_id .*\\): duplicate instr_id"):
        evaluate([_pred(episodes[0]), _pred(episodes[0])], episodes, graphs)
    with pytest.raises(DataError, match=f"{len(episodes) - 1} episodes have no prediction"):
        evaluate([_pred(episodes[0])], episodes, graphs, require_all=True)
    test = load_task("r2r", "test", source, graphs)
    with pytest.raises(DataError, match="no reference paths"):
        evaluate([], test, graphs)


def test_load_predictions_errors(tmp_path):
    with pytest.raises(DataError, match="file not found"):
        load_predictions(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text("[{")
    with pytest.raises(DataError, match="bad.json: malformed JSON"):
        load_predictions(bad)
    good = tmp_path / "good.json"
    good.write_text(json.dumps([]))
    assert load_predictions(good) == []
