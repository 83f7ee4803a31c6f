"""Metric values computed by hand on a line graph, and the vectorised version against the plain one."""

import math
import random

import numpy as np
import pytest

from stratxplore.eval.metrics import batch_metrics, episode_metrics, summarize

E = math.exp


def both(graph, pred, ref):
    """The plain and the batched result must agree; return one of them."""
    plain = episode_metrics(graph.distances, pred, ref)
    batched = batch_metrics([graph.distances], [pred], [ref])
    for k, v in plain.items():
        assert batched[k][0] == pytest.approx(v, abs=1e-12), k
    return plain


def test_exact_path(line_graph):
    m = both(line_graph, [0, 1, 2], [0, 1, 2])
    assert m == pytest.approx({"tl": 2, "ne": 0, "sr": 1, "osr": 1, "spl": 1, "ndtw": 1, "sdtw": 1, "cls": 1})


def test_revisit(line_graph):
    # 0 -> 1 -> 0 -> 1 -> 2: TL 4; the DTW table, row by row (columns r = 0, 1, 2):
    #   p=0: 0 1 3 | p=1: 1 0 1 | p=0: 1 1 2 | p=1: 2 1 2 | p=2: 4 2 1  ->  DTW 1;
    # PC 1 (every reference node visited), EPL 2, LS = 2 / (2 + |2 - 4|) = 0.5.
    m = both(line_graph, [0, 1, 0, 1, 2], [0, 1, 2])
    assert m == pytest.approx({"tl": 4, "ne": 0, "sr": 1, "osr": 1, "spl": 0.5,
                               "ndtw": E(-1 / 9), "sdtw": E(-1 / 9), "cls": 0.5})


def test_teleport_through_non_adjacent_nodes(line_graph):
    # 0 jumps to 3: TL counts the geodesic 3 m; NE = d(3, 2) = 1 < 3 so it succeeds; DTW = 2.
    m = both(line_graph, [0, 3], [0, 1, 2])
    pc = (1 + 2 * E(-1 / 3)) / 3
    epl = 2 * pc
    assert m == pytest.approx({"tl": 3, "ne": 1, "sr": 1, "osr": 1, "spl": 2 / 3, "ndtw": E(-2 / 9),
                               "sdtw": E(-2 / 9), "cls": pc * epl / (epl + abs(epl - 3))})


def test_zero_length_reference(line_graph):
    # Staying put on a zero-length reference: SPL divides by the 0.01 floor and is 0; LS is 0/0, defined as 1.
    assert both(line_graph, [2], [2]) == pytest.approx(
        {"tl": 0, "ne": 0, "sr": 1, "osr": 1, "spl": 0, "ndtw": 1, "sdtw": 1, "cls": 1})
    # Wandering one metre off it: EPL 0 against TL 1 gives LS 0.
    assert both(line_graph, [2, 3], [2]) == pytest.approx(
        {"tl": 1, "ne": 1, "sr": 1, "osr": 1, "spl": 0, "ndtw": E(-1 / 3), "sdtw": E(-1 / 3), "cls": 0})


def test_failure_with_oracle_success(line_graph):
    # Passes the goal and ends 8 m past it: no success, but oracle success.
    m = both(line_graph, [0, 1, 2, 3, 4], [0, 1, 2])
    assert (m["ne"], m["sr"], m["osr"], m["spl"], m["sdtw"]) == (8, 0, 1, 0, 0)
    assert m["tl"] == 10


def test_success_threshold_is_strict(line_graph):
    m = both(line_graph, [0, 1, 2, 3], [0])  # ends exactly 3 m from the goal
    assert m["ne"] == 3 and m["sr"] == 0 and m["osr"] == 1


def test_batch_matches_plain_on_real_random_walks(graphs, source):
    from stratxplore.data.r2r import load_episodes

    rng = random.Random(0)
    dists, preds, refs = [], [], []
    for ep in load_episodes(source, "val_seen")[:300]:
        g = graphs[ep.scan]
        ref = [g.node(v) for v in ep.path]
        pred = [ref[0]]
        for _ in range(rng.randint(0, 12)):
            pred.append(int(rng.choice(g.neighbours[pred[-1]])))
        dists.append(g.distances), preds.append(pred), refs.append(ref)
    batched = batch_metrics(dists, preds, refs, chunk=37)  # several chunks, mixed scans
    for e in range(len(preds)):
        plain = episode_metrics(dists[e], preds[e], refs[e])
        for k, v in plain.items():
            assert batched[k][e] == pytest.approx(v, abs=1e-9), (e, k)


def test_summary_reports_percentages():
    per = {k: np.array([1.0, 0.0]) for k in ("tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw", "cls")}
    s = summarize(per)
    assert s["sr"] == 50 and s["tl"] == 0.5 and s["episodes"] == 2
