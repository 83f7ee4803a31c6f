import pytest

from stratxplore.data.r2r import load_r2r, load_released, r2r_file
from stratxplore.data.r4r import generate_r4r, r4r_stats

PUBLISHED = {"val_seen": (115, 1035), "val_unseen": (5018, 45162), "train": (25930, 233613)}


@pytest.fixture(scope="module")
def r4r(source, graphs):
    # the published train is the released one, the selection split's houses included
    return {split: generate_r4r(load_released(source, r2r_file(split)), graphs) for split in PUBLISHED}


def test_r4r_train_and_heldout_are_the_published_train_split_by_house(r4r, source, graphs):
    parts = [generate_r4r(load_r2r(source, split), graphs) for split in ("train", "heldout")]
    assert sum(map(len, parts)) == len(r4r["train"])


def test_val_seen_matches_the_published_counts_exactly(r4r):
    stats = r4r_stats(r4r["val_seen"])
    assert (stats["paths"], stats["instructions"]) == PUBLISHED["val_seen"]


@pytest.mark.parametrize("split", ["val_unseen", "train"])
def test_other_splits_within_half_a_percent(r4r, split):
    stats = r4r_stats(r4r[split])
    paths, instructions = PUBLISHED[split]
    assert abs(stats["paths"] - paths) <= 0.005 * paths
    assert abs(stats["instructions"] - instructions) <= 0.005 * instructions


def test_joined_paths_are_first_bridge_second(r4r, source, graphs):
    by_id = {p.path_id: p for p in load_r2r(source, "val_seen")}
    for rec in r4r["val_seen"]:
        first, second = by_id[rec["first_path_id"]], by_id[rec["second_path_id"]]
        g = graphs[rec["scan"]]
        bridge = g.path(first.path[-1], second.path[0])
        assert rec["path"] == list(first.path[:-1]) + bridge + list(second.path[1:])
        assert all(a != b for a, b in zip(rec["path"], rec["path"][1:]))  # no repeated node at a join
        assert g.distance(first.path[-1], second.path[0]) <= 3.0
        assert len(rec["instructions"]) == 9 and rec["heading"] == first.heading
        assert rec["instructions"][5] == first.instructions[1].strip() + " " + second.instructions[2].strip()
        assert rec["shortest_path"][0] == rec["path"][0] and rec["shortest_path"][-1] == rec["path"][-1]
        assert rec["shortest_path_distance"] == pytest.approx(g.distance(rec["path"][0], rec["path"][-1]))
