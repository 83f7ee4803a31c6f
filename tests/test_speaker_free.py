"""The speaker-free augmentation: paths in training houses only, instructions from the turns and the objects."""

import json
import math
import random

import numpy as np
import pytest

from conftest import TINY, make_graph
from stratxplore.cli.main import main
from stratxplore.data.errors import DataError
from stratxplore.data.heldout import HELDOUT_SCANS
from stratxplore.data.objects import AnnotatedObject, load_objects
from stratxplore.data.r2r import check_references, load_r2r, parse_paths
from stratxplore.train.config import replaced
from stratxplore.train.speaker_free import describe_path, sample_paths, turn
from stratxplore.train.trainer import Trainer


@pytest.mark.parametrize("before, after, climb, kind", [
    (0.0, 0.2, 0.0, "straight"), (0.0, math.pi / 2, 0.0, "right"), (0.0, -math.pi / 2, 0.0, "left"),
    (0.0, math.pi, 0.0, "around"), (3.0, -3.0, 0.0, "straight"), (0.0, 1.5, 1.6, "up"), (0.0, 0.0, -1.2, "down"),
])
def test_each_move_is_named_by_its_turn_or_its_climb(before, after, climb, kind):
    assert turn(before, after, climb) == kind


def test_an_l_shaped_walk_reads_straight_then_right_toward_what_is_ahead_and_stops_by_the_goal_s_object():
    # v0 (0, 0) -> v1 (0, 2) -> v2 (2, 2): north, then east (headings clockwise from +y)
    graph = make_graph([(0, 0, 0), (0, 2, 0), (2, 2, 0)], [(0, 1), (1, 2)])
    east = next(h for h in graph.hops[1] if h.target == 2).view
    sofa = AnnotatedObject("1", "sofa", np.array([east]), np.array([[0.0, 0.0, 300.0, 200.0]]))
    wall = AnnotatedObject("2", "wall", np.array([east]), np.array([[0.0, 0.0, 600.0, 400.0]]))
    lamp = AnnotatedObject("3", "lamp", np.array([15]), np.array([[0.0, 0.0, 50.0, 90.0]]))
    objects = {("toy", "v1"): [sofa, wall], ("toy", "v2"): [lamp]}
    rng = random.Random(0)
    texts = {describe_path(graph, [0, 1, 2], 0.0, objects, rng) for _ in range(40)}
    assert all(t.split(". ")[0] in ("Walk straight", "Go forward", "Continue straight") for t in texts)
    assert all(t.endswith(("the lamp.",)) for t in texts)  # the goal's largest object (the wall locates nothing)
    assert any("right and walk" in t and "the sofa" in t for t in texts) and not any("wall" in t for t in texts)


def test_sampled_paths_are_r2r_records_of_training_houses_and_repeat_by_seed(source, graphs):
    scans = sorted({p.scan for p in load_r2r(source, "train")})
    objects = load_objects(source)
    records = sample_paths(graphs, scans, objects, 30, seed=3)
    assert records == sample_paths(graphs, scans, objects, 30, seed=3) != sample_paths(graphs, scans, objects, 30)
    paths = parse_paths(records, "augmented")
    check_references(paths, lambda scan: graphs[scan].index, "augmented")
    for p in paths:
        g = graphs[p.scan]
        nodes = [g.node(v) for v in p.path]
        assert 4 <= len(nodes) - 1 <= 6 and nodes == g.path_nodes(nodes[0], nodes[-1])  # a shortest path
        assert p.distance == pytest.approx(g.distances[nodes[0], nodes[-1]]) and len(p.instructions) == 3
        assert p.scan not in HELDOUT_SCANS
    with pytest.raises(ValueError, match="held-out houses are in no training set"):
        sample_paths(graphs, sorted(HELDOUT_SCANS)[:1], objects, 1)


def test_a_run_trains_on_the_augmentation_beside_train_and_refuses_a_held_out_house(tmp_path, source, graphs,
                                                                                      capsys):
    out = tmp_path / "aug.json"
    assert main(["data", "augment", "--paths", "5", "--out", str(out), "--quiet"]) == 0
    assert "wrote 5 paths, 15 instructions" in capsys.readouterr().out
    config = replaced(TINY, augment=str(out))
    trainer = Trainer(config, tmp_path / "run", source, progress=False)
    ids = {ep.instr_id for ep in trainer.episodes}
    assert {f"sf{k}_{i}" for k in range(5) for i in range(3)} <= ids
    records = json.loads(out.read_text())
    held = sorted(HELDOUT_SCANS)[0]
    records[0].update(scan=held, path=list(graphs[held].ids[:1]))
    out.write_text(json.dumps(records))
    with pytest.raises(DataError, match="is a held-out house"):
        Trainer(config, tmp_path / "run2", source, progress=False)
