import random

from conftest import make_graph
from stratxplore.train.perturb import kind_distribution, perturb_path


def corridor():
    """v0 - v1 - v2 - v3 - v4 in a line, with a side room v5 off v2 and v6 off v5 (1 m steps)."""
    return make_graph([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0), (4, 0, 0), (2, 1, 0), (2, 2, 0)],
                      [(0, 1), (1, 2), (2, 3), (3, 4), (2, 5), (5, 6)])


def test_frontier_detour_labels():
    g = corridor()
    for seed in range(50):
        p = perturb_path(g, [0, 1, 2, 3, 4], random.Random(seed), kinds=["frontier"])
        if p is not None:
            break
    assert p.route == [0, 1, 2, 5, 2, 3, 4]
    assert p.labels == [0, 0, 0, 1, 0, 0, 0] and p.detour_at == 3


def test_nearby_detour_is_not_a_neighbour_and_walks_back():
    g = corridor()
    p = perturb_path(g, [0, 1, 2, 3, 4], random.Random(0), kinds=["nearby"], nearby_radius=2.5)
    assert p is not None and p.kind == "nearby"
    i = p.detour_at - 1
    away = p.route[p.labels.index(1):][p.labels[p.labels.index(1):].count(1) - 1]
    assert away not in g.adjacent[p.route[i]] and away not in (0, 1, 2, 3, 4)
    # Here the way back meets the path at once: 3 -> 2 -> 5 out (deviated), 2 -> 3 -> 4 back on the path.
    assert p.route == [0, 1, 2, 3, 2, 5, 2, 3, 4] and p.labels == [0, 0, 0, 0, 1, 1, 0, 0, 0]
    assert all(g.adjacent[a] and b in g.adjacent[a] for a, b in zip(p.route, p.route[1:]))
    assert p.route[-1] == 4 and p.labels[-1] == 0


def test_backtrack_is_a_deviation():
    g = corridor()
    p = perturb_path(g, [0, 1, 2, 3, 4], random.Random(3), kinds=["backtrack"])
    assert p is not None
    back = p.labels[p.detour_at:]
    assert back[0] == 1 and p.route[-1] == 4
    assert kind_distribution([p, None]) == {"backtrack": 1, "frontier": 0, "nearby": 0, "none": 1}


def test_recovering_is_the_off_path_way_back():
    g = corridor()
    drawn = (perturb_path(g, [0, 1, 2, 3, 4], random.Random(seed), kinds=["nearby"], nearby_radius=2.0)
             for seed in range(100))
    p = next(p for p in drawn if p is not None and 6 in p.route)  # v6 is 2 m from v2, and not its neighbour
    far = p.route.index(6)
    assert p.labels[:far + 1].count(1) >= 1 and p.labels[far] == 1
    assert p.labels[far + 1:] == [2 if n not in (0, 1, 2, 3, 4) else 0 for n in p.route[far + 1:]]
    assert 2 in p.labels  # v5 on the way back from v6 is off the path: recovering
