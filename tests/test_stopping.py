"""Where an agent stops: each failure's class on a hand-made line, and the table's bins."""

import pytest

from conftest import make_graph
from stratxplore.data.r2r import Episode
from stratxplore.experiments.stopping import stop_record, stopping_table

# v0 .. v6 on a line, 2 m apart, and v7 2 m off v1's side
LINE = make_graph([(2 * i, 0, 0) for i in range(7)] + [(2, 2, 0)],
                  [(i, i + 1) for i in range(6)] + [(1, 7)])
EP = Episode("toy_0", "toy", 0, tuple(f"v{i}" for i in range(5)), 0.0, "walk down the hall")  # 8 m, goal v4


@pytest.mark.parametrize("walk, kind, progress", [
    (["v0", "v1", "v2", "v3", "v4"], "success", 1.0),
    (["v0", "v1", "v2", "v3"], "success", 0.75),  # 2 m from the goal
    (["v0", "v1"], "short", 0.25),
    (["v0", "v1", "v2", "v3", "v4", "v5", "v6"], "passed the goal", 1.0),
    (["v0", "v1", "v7"], "short", 0.25),
])
def test_each_end_is_classed_by_where_it_lies_along_the_reference(walk, kind, progress):
    r = stop_record(LINE, EP, walk)
    assert (r["kind"], r["progress"], r["length"]) == (kind, pytest.approx(progress), pytest.approx(8.0))
    assert r["moves"] == len(walk) - 1 and r["reference_moves"] == 4


def test_the_table_bins_by_reference_length_and_adds_a_row_for_all():
    records = [dict(stop_record(LINE, EP, ["v0", "v1"]), length=length) for length in (5.0, 12.0, 12.5, 50.0)]
    rows = {r["bin"]: r for r in stopping_table(records)}
    assert [rows[b]["episodes"] for b in ("0 to 10 m", "10 to 15 m", "40 m and more", "all")] == [1, 2, 1, 4]
    assert rows["all"]["short"] == 100.0 and rows["all"]["success"] == 0.0


def test_an_end_beside_the_path_s_end_but_not_at_the_goal_is_astray():
    # v0 -> v1 -> v2, 5 m each, and v3 off the last leg: 3.6 m from the goal, 4.2 m from v1
    graph = make_graph([(0, 0, 0), (5, 0, 0), (10, 0, 0), (8, 3, 0)], [(0, 1), (1, 2), (1, 3), (3, 2)])
    ep = Episode("toy_0", "toy", 0, ("v0", "v1", "v2"), 0.0, "walk to the end")
    r = stop_record(graph, ep, ["v0", "v1", "v3"])
    assert (r["kind"], r["progress"]) == ("astray", 1.0)
