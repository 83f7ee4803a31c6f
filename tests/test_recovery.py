"""Memories, frontier selection and the switch: by hand, as properties over random graphs, and end to end."""

import math

import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stratxplore.recovery import (
    ActionMemory,
    RecoveryConfig,
    RecoveryModule,
    SceneObjectMemory,
    ScoreConfig,
    StepInput,
    select_frontier,
    should_explore,
)
from stratxplore.recovery.scores import dtw, dtw_with_steps, euclidean_costs, warping_alignment_score
from stratxplore.recovery.targets import confidence_targets, deviation_label_codes

E2 = np.eye(2)


def two_step_memory():
    """a (start) sees b and c; the agent moves to b, which sees a and d."""
    m = ActionMemory(2)
    m.observe(0, "a", ["b", "c"], [0.7, 0.3], [1, 1], E2[0], np.array([[0, 1.0], [1, 1]]))
    m.observe(1, "b", ["a", "d"], [0.2, 0.8], [1, 2], E2[1], np.array([[0, 0.0], [1, 0]]))
    return m


def test_action_memory_by_hand():
    m = two_step_memory()
    assert {v: (n.t_obs, n.visited) for v, n in m.nodes.items()} == {
        "a": (1, True), "b": (1, True), "c": (0, False), "d": (1, False)}
    assert m.scores["a"]["b"] == 0 and m.scores["b"]["a"] == 0  # between visited nodes: zeroed
    assert m.action_score("c") == pytest.approx(0.3) and m.action_score("d") == pytest.approx(0.8)
    assert m.knowledge("c").tolist() == [1, 1] and m.knowledge("b").tolist() == [0, 1]
    assert m.path("a", "d") == ["a", "b", "d"]
    # Scores are normalised within the neighbourhood: (2, 6) is (0.25, 0.75).
    n = ActionMemory()
    n.observe(0, "x", ["y", "z"], [2, 6])
    assert n.action_score("z") == pytest.approx(0.75)
    # A frontier seen from two nodes sums both directions.
    m.observe(2, "d", ["c"], [1.0], [1], E2[0], np.array([[2.0, 0]]))
    assert m.knowledge("c").tolist() == [3, 1] and m.nodes["c"].t_obs == 2


def test_selection_by_hand():
    m = two_step_memory()
    scene = SceneObjectMemory(2)
    assert scene.update(E2[0])
    sel = select_frontier(m, scene, np.array([[1.0, 0]]), t=2, start="a", current="b")
    d, c = sel.ranked
    # d: S_act 0.8 > 0.5 so aligned: K_path (1,0), (0,1), (1,0) against one entity (1,0): DTW sqrt(2).
    assert d.node == "d" and d.recency == pytest.approx(math.exp(-0.1)) and d.novelty == pytest.approx(1)
    assert d.alignment == pytest.approx(math.exp(-math.sqrt(2) / 3))
    assert d.score == pytest.approx(0.8 * math.exp(-0.1) * (1 + math.exp(-math.sqrt(2) / 3)))
    # c: S_act 0.3, not aligned; knowledge (1,1) against memory (1,0): inverse cosine sqrt(2).
    assert c.alignment == 0 and c.novelty == pytest.approx(math.sqrt(2))
    assert c.score == pytest.approx(0.3 * math.exp(-0.2) * math.sqrt(2))
    assert d.probability + c.probability == pytest.approx(1)
    assert sel.target == "d" and sel.path == ["b", "d"]
    # At t = 1 the frontier d was just seen: only c is a candidate.
    assert [f.node for f in select_frontier(m, scene, np.zeros((0, 2)), 1, "a", "b").ranked] == ["c"]


def test_open_cases_of_selection():
    m = two_step_memory()
    scene = SceneObjectMemory(2)
    no_entities = select_frontier(m, scene, np.zeros((0, 2)), 2, "a", "b")
    assert all(f.alignment == 0 for f in no_entities.ranked)
    assert all(f.novelty == 10 for f in no_entities.ranked)  # empty memory: maximally novel
    lone = ActionMemory(2)
    lone.observe(0, "a", [], [])
    assert select_frontier(lone, scene, np.zeros((0, 2)), 1, "a", "a").target is None  # no frontier left
    # Zero knowledge and zero action scores everywhere: the ranking falls back on recency, then discovery order.
    flat = ActionMemory(2)
    flat.observe(0, "a", ["b", "c"], [0, 0])
    flat.observe(1, "b", ["e"], [0])
    sel = select_frontier(flat, SceneObjectMemory(2), np.zeros((0, 2)), 2, "a", "b")
    assert [f.node for f in sel.ranked] == ["e", "c"] and sel.ranked[0].probability == 0.5


def test_scene_memory_gate():
    mem = SceneObjectMemory(2, novelty_gate=2.0)
    assert not mem.update(np.zeros(2))  # a zero vector is never novel
    assert mem.update(np.array([1.0, 0]))  # empty memory: admitted
    assert not mem.update(np.array([1.0, 0.5]))  # cosine 0.89: inverse 1.12
    assert mem.update(np.array([0.0, 1]))  # orthogonal to the sum (1, 0)
    assert not mem.update(np.array([1.0, 1]))  # cosine 1 against (1, 1)
    assert len(mem) == 2 and mem.total.tolist() == [1, 1]


@settings(max_examples=300, deadline=None)
@given(conf=st.lists(st.floats(0, 1), max_size=8), threshold=st.floats(0, 1))
def test_switch_fires_exactly_when_all_confidences_are_below(conf, threshold):
    assert should_explore(conf, threshold) == all(c < threshold for c in conf)


@st.composite
def explorations(draw):
    """A random connected graph, a random walk on it with random scores and knowledge, and a time to select."""
    n = draw(st.integers(3, 14))
    tree = [(i, draw(st.integers(0, i - 1))) for i in range(1, n)]
    extra = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=n))
    g = nx.Graph(tree + [(a, b) for a, b in extra if a != b])
    steps = draw(st.integers(1, 10))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    return g, steps, rng, draw(st.sampled_from(["paper", "released"]))


@settings(max_examples=150, deadline=None)
@given(case=explorations())
def test_selection_properties_on_random_graphs(case):
    g, steps, rng, variant = case
    config = ScoreConfig() if variant == "paper" else ScoreConfig.released()
    dim = 3
    memory, scene, node = ActionMemory(dim), SceneObjectMemory(dim), 0
    entities = rng.normal(size=(int(rng.integers(0, 4)), dim))
    for t in range(steps):
        nbrs = sorted(g.neighbors(node))
        know = rng.normal(size=dim) * rng.integers(0, 2)  # zero vectors too
        memory.observe(t, str(node), [str(v) for v in nbrs], rng.random(len(nbrs)), rng.random(len(nbrs)) + 0.1,
                       know, rng.normal(size=(len(nbrs), dim)))
        scene.update(know)
        node = int(rng.choice(nbrs))
    current = memory.visited()[-1]
    sel = select_frontier(memory, scene, entities, steps, "0", current, config)
    frontiers = set(memory.frontiers())
    for f in sel.ranked:
        assert f.node in frontiers and f.t_obs < steps
        assert all(math.isfinite(x) and x >= 0 for x in (f.action, f.recency, f.novelty, f.alignment, f.score))
    if sel.ranked:
        assert sum(f.probability for f in sel.ranked) == pytest.approx(1)
        assert sel.target == sel.ranked[0].node and not memory.nodes[sel.target].visited
        assert sel.path[0] == current and sel.path[-1] == sel.target
        assert all(g.has_edge(int(a), int(b)) for a, b in zip(sel.path, sel.path[1:]))
        assert all(memory.nodes[v].visited for v in sel.path[:-1])
        scores = [f.score for f in sel.ranked]
        assert scores == sorted(scores, reverse=True)
    else:
        assert sel.target is None


def test_recency_orders_otherwise_equal_frontiers():
    # Both frontiers get S_act 0.5 and the same knowledge; "old" was seen at step 0 from a, "new" at step 1 from b.
    m = ActionMemory(1)
    m.observe(0, "a", ["old", "b"], [1.0, 1.0], [1, 1], np.ones(1), np.ones((2, 1)))
    m.observe(1, "b", ["new", "a"], [1.0, 1.0], [1, 1], np.ones(1), np.ones((2, 1)))
    sel = select_frontier(m, SceneObjectMemory(1), np.zeros((0, 1)), 2, "a", "b")
    assert {f.node: f.action for f in sel.ranked} == {"new": 0.5, "old": pytest.approx(0.5)}
    assert [f.node for f in sel.ranked][0] == "new" and sel.ranked[0].recency > sel.ranked[1].recency


def test_module_step_counts_and_routes():
    module = RecoveryModule(np.zeros((0, 2)), 2)
    d0 = module.step(StepInput("a", ["b", "c"], [0.7, 0.3], [0.9, 0.1]))
    assert not d0.explore and module.t == 1
    d1 = module.step(StepInput("b", ["a", "d"], [0.5, 0.5], [0.1, 0.2]))  # nobody confident: explore
    assert d1.explore and d1.route == ["a", "c"] and module.explorations == 1


def test_training_targets():
    assert confidence_targets(np.array([0.0, 1.5, 6.0])).tolist() == [1, 0.5, 0]
    soft = confidence_targets(np.array([0.0, 1.0]), variant="softmax")
    assert soft.sum() == pytest.approx(1) and soft[0] > soft[1]
    assert deviation_label_codes() == {"on_track": 0, "deviated": 1, "recovering": 2}
    assert deviation_label_codes(swapped=True) == {"on_track": 0, "deviated": 2, "recovering": 1}


# Frontier score options, and tests that fail on wrong versions of the paper's definitions.
def test_s_act_sums_every_incoming_edge():
    m = two_step_memory()
    m.observe(2, "d", ["c"], [1.0], [1], E2[0], np.array([[2.0, 0]]))
    assert m.action_score("c") == pytest.approx(0.3 + 1.0)  # from a (0.3) and from d (1.0), not the last alone


def test_alignment_gate_is_strict():
    m = ActionMemory(2)
    m.observe(0, "a", ["b", "c", "e"], [0.5, 0.49, 0.01], [1, 1, 1], E2[0], np.array([[1.0, 0], [1, 0], [1, 0]]))
    m.observe(1, "e", ["a"], [1.0], [1], E2[0], np.zeros((1, 2)))
    ranked = {f.node: f for f in select_frontier(m, SceneObjectMemory(2), np.array([E2[0]]), 2, "a", "e").ranked}
    assert ranked["b"].action == pytest.approx(0.5) and ranked["b"].alignment == 0  # S_act > 0.5, not >=
    loose = ScoreConfig(alignment_min_action=0.49)
    ranked = {f.node: f for f in select_frontier(m, SceneObjectMemory(2), np.array([E2[0]]), 2, "a", "e",
                                                 loose).ranked}
    assert ranked["b"].alignment > 0 and ranked["c"].alignment == 0


def test_k_path_follows_the_shortest_path_in_metres_not_hops():
    """a - c is one hop of 5 m; a - b - c two hops of 1 m: K_path to f passes b."""
    k = {"a": np.array([1.0, 0]), "b": np.array([0, 3.0]), "c": np.array([1.0, 1])}
    m = ActionMemory(2)
    m.observe(0, "a", ["b", "c"], [0.5, 0.5], [1, 5], k["a"], np.zeros((2, 2)))
    m.observe(1, "b", ["a", "c"], [0.5, 0.5], [1, 1], k["b"], np.zeros((2, 2)))
    m.observe(2, "c", ["a", "b", "f"], [0.1, 0.1, 0.8], [5, 1, 1], k["c"], np.array([[0, 0], [0, 0], [2.0, 0]]))
    entities = np.array([E2[0], E2[1]])
    f = {x.node: x for x in select_frontier(m, SceneObjectMemory(2), entities, 3, "a", "c").ranked}["f"]
    path = np.array([k["a"], k["b"], k["c"], [2.0, 0]])
    assert f.alignment == pytest.approx(math.exp(-dtw(path, entities) / (4 * 2)))


def test_unit_alignment_ignores_how_many_objects_were_summed():
    def alignment(scale, config):
        m = ActionMemory(2)
        m.observe(0, "a", ["b", "c"], [0.9, 0.1], [1, 1], scale * E2[0], scale * np.array([[1.0, 1], [0, 1]]))
        m.observe(1, "c", ["a"], [1.0], [1], scale * E2[1], np.zeros((1, 2)))
        sel = select_frontier(m, SceneObjectMemory(2), np.array([E2[0]]), 2, "a", "c", config)
        return {f.node: f.alignment for f in sel.ranked}["b"]

    assert alignment(1, ScoreConfig()) != pytest.approx(alignment(8, ScoreConfig()))
    unit = ScoreConfig(alignment_vectors="unit")
    assert alignment(1, unit) == pytest.approx(alignment(8, unit))
    # K_path: a (1, 0) and b (1, 1) / sqrt(2) against the entity (1, 0).
    assert alignment(8, unit) == pytest.approx(math.exp(-(0 + math.sqrt(2 - math.sqrt(2))) / 2))


def brute_force_dtw(costs):
    """Every monotone warping path from (0, 0) to (n-1, m-1): (cost, cells)."""
    n, m = costs.shape
    out, stack = [], [((0, 0), costs[0, 0], 1)]
    while stack:
        (i, j), c, cells = stack.pop()
        if (i, j) == (n - 1, m - 1):
            out.append((c, cells))
            continue
        for di, dj in ((1, 0), (0, 1), (1, 1)):
            if i + di < n and j + dj < m:
                stack.append(((i + di, j + dj), c + costs[i + di, j + dj], cells + 1))
    return out


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4), st.integers(0, 2**16))
def test_dtw_with_steps_is_the_cheapest_warping_path_and_its_length(n, m, seed):
    rng = np.random.default_rng(seed)
    a, b = rng.integers(-2, 3, (n, 2)).astype(float), rng.integers(-2, 3, (m, 2)).astype(float)
    distance, steps = dtw_with_steps(a, b)
    paths = brute_force_dtw(euclidean_costs(a, b))
    best = min(c for c, _ in paths)
    assert distance == pytest.approx(best) and distance == pytest.approx(dtw(a, b))
    assert steps == min(cells for c, cells in paths if c <= best + 1e-9)
    assert warping_alignment_score(distance, steps) == pytest.approx(math.exp(-distance / steps))


def test_warping_path_alignment_in_selection():
    m = two_step_memory()
    entities = np.array([E2[0], E2[1]])
    config = ScoreConfig(dtw_denominator="warping_path")
    d = select_frontier(m, SceneObjectMemory(2), entities, 2, "a", "b", config).ranked[0]
    path = np.array([E2[0], E2[1], E2[0]])  # a, b, then d's direction (1, 0)
    assert d.node == "d" and d.alignment == pytest.approx(warping_alignment_score(*dtw_with_steps(path, entities)))


def test_novelty_against_the_current_viewpoint():
    m = two_step_memory()  # the agent stands at b, whose knowledge is (0, 1)
    scene = SceneObjectMemory(2)
    scene.update(E2[0])
    ranked = {f.node: f for f in select_frontier(m, scene, np.zeros((0, 2)), 2, "a", "b",
                                                 ScoreConfig(novelty_reference="current")).ranked}
    assert ranked["c"].novelty == pytest.approx(math.sqrt(2))  # (1, 1) against (0, 1)
    assert ranked["d"].novelty == 10  # (1, 0) is orthogonal to (0, 1): capped


def test_selection_after_a_relocation_keeps_to_the_reachable_part():
    """A kidnapping cuts the known graph in two: frontiers on the far side cannot be walked to."""
    m = ActionMemory(2)
    m.observe(0, "a", ["b", "c"], [0.9, 0.1], [1, 1], E2[0], np.zeros((2, 2)))
    m.observe(1, "x", ["y"], [0.2], [1], E2[1], np.zeros((1, 2)))  # relocated to x, not adjacent to a
    m.observe(2, "y", ["x", "z"], [0.2, 0.8], [1, 1], E2[1], np.zeros((2, 2)))
    # z is aligned (S_act 0.8) but has no known path from the start: S_align 0, not a failure.
    sel = select_frontier(m, SceneObjectMemory(2), np.array([E2[0]]), 3, "a", "y")
    assert sel.target == "z" and [f.node for f in sel.ranked] == ["z"] and sel.path == ["y", "z"]
    assert sel.ranked[0].alignment == 0
    module = RecoveryModule(np.array([E2[0]]), 2)
    module.step(StepInput("a", ["b", "c"], [0.9, 0.1], [0.9, 0.9]))
    decision = module.step(StepInput("x", ["y"], [1.0], [0.1]))  # only y, just offered: nothing to explore
    assert not decision.explore


def test_score_options_are_checked():
    for bad in ({"alignment_vectors": "cosine"}, {"novelty_reference": "start"}, {"dtw_denominator": "sum"},
                {"dropped": ("smell",)}):
        with pytest.raises(ValueError, match="scores."):
            ScoreConfig(**bad)
    assert ScoreConfig(dropped=["action"]).dropped == ("action",)  # a JSON list: the config stays hashable
    # RecoveryConfig.released() is the released code's scores with the switch as given.
    assert RecoveryConfig.released(confidence_threshold=0.2) == RecoveryConfig(confidence_threshold=0.2,
                                                                               scores=ScoreConfig.released())


@pytest.mark.slow
def test_the_agent_feeds_the_memories_what_the_paper_says(source, graphs, val_seen):
    """Visited knowledge over the directions without a candidate; each candidate's own direction for frontiers;
    the scene-object memory updated."""
    from stratxplore.agents.factory import AgentFactory, AgentOptions
    from stratxplore.agents.recovery_agent import RecoveryAgent
    from stratxplore.env import BatchEnv
    from stratxplore.features.knowledge import visited_knowledge

    factory = AgentFactory(source, graphs, AgentOptions(embedding="glove"))
    observations = factory.observations()
    agent = RecoveryAgent(factory.make("heuristic").policy, observations, RecoveryConfig(confidence_threshold=0.0))
    for episode in val_seen[:40]:
        o = BatchEnv(graphs).reset([episode])[0]
        knowledge = observations.knowledge(o.scan, o.viewpoint)
        views = [c.view_index for c in o.candidates]
        if np.any(knowledge[views]) and np.any(visited_knowledge(knowledge, views)):
            break
    agent.reset([o])
    agent.act([o])
    module = agent.modules[o.instr_id]
    here = module.memory.knowledge(o.viewpoint)
    np.testing.assert_allclose(here, visited_knowledge(knowledge, views))
    assert not np.allclose(here, knowledge.sum(0))  # not all 36 directions
    for c in o.candidates:
        np.testing.assert_allclose(module.memory.knowledge(c.viewpoint_id), knowledge[c.view_index])
    assert len(module.scene) == 1 and np.allclose(module.scene.total, here)
