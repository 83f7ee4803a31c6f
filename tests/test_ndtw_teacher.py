"""The nDTW teacher (DUET's ``--expert_policy ndtw``): it follows the reference where the shortest teacher cuts
corners, its DTW rows are the metric's, and off the reference it picks the map node of highest nDTW."""

import random

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import TINY, make_graph, tiny_policy
from stratxplore.data.r2r import Episode
from stratxplore.env.batch import BatchEnv
from stratxplore.env.tasks import load_task
from stratxplore.eval.metrics import episode_metrics
from stratxplore.train import imitation
from stratxplore.train.config import RolloutConfig, TrainConfig
from stratxplore.train.teacher import Labeller, walk_dtw

# A square loop of 2 m sides, v0 -> v1 -> v2 -> v3, with a short way back v0 -> v4 -> v3 below it.
LOOP = make_graph([(0, 0, 0), (0, 2, 0), (2, 2, 0), (2, 0, 0), (1, -0.5, 0)],
                  [(0, 1), (1, 2), (2, 3), (0, 4), (4, 3)])
AROUND = ("v0", "v1", "v2", "v3")


def _views(scan, viewpoint):
    return np.zeros((36, TINY.model.feature_dim), np.float32)


def _walk(teacher: str, graphs, episodes, max_steps=8) -> dict[str, list[str]]:
    """Where the teacher-forced rollout under ``teacher`` takes each episode."""
    env = BatchEnv(graphs)
    for _ in imitation.teacher_rollout(tiny_policy(_views, graphs), episodes, graphs, max_steps, "progress", 3.0,
                                       teacher, env=env):
        pass
    return {t["instr_id"]: [v for v, *_ in t["trajectory"]] for t in env.trajectories()}


def _deduplicated(path):
    return [v for i, v in enumerate(path) if i == 0 or v != path[i - 1]]


def test_on_a_loop_the_shortest_teacher_cuts_the_corner_and_the_ndtw_teacher_follows_the_path():
    ep = Episode("toy_0", "toy", 0, AROUND, 0.0, "walk around the room")
    graphs = {"toy": LOOP}
    assert _deduplicated(_walk("shortest", graphs, [ep])["toy_0"]) == ["v0", "v4", "v3"]
    assert _deduplicated(_walk("ndtw", graphs, [ep])["toy_0"]) == list(AROUND)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 4), min_size=1, max_size=9), st.lists(st.integers(0, 4), min_size=1, max_size=7))
def test_the_teacher_s_dtw_row_gives_the_metric_s_ndtw(walk, ref):
    row = walk_dtw(walk, ref, LOOP.distances)
    ndtw = float(np.exp(-row[-1] / (len(ref) * 3.0)))
    assert ndtw == pytest.approx(episode_metrics(LOOP.distances, walk, ref)["ndtw"], rel=1e-9, abs=1e-12)


def test_on_r4r_the_ndtw_teacher_walks_the_reference_and_the_shortest_one_does_not(source, graphs):
    episodes = random.Random(0).sample(load_task("r4r", "val_seen", source, graphs), 12)
    ndtw = {"shortest": [], "ndtw": []}
    for teacher in ndtw:
        walks = _walk(teacher, graphs, episodes, max_steps=40)
        for ep in episodes:
            g = graphs[ep.scan]
            ndtw[teacher].append(episode_metrics(g.distances, [g.node(v) for v in walks[ep.instr_id]],
                                                 [g.node(v) for v in ep.path])["ndtw"])
            if teacher == "ndtw":
                assert _deduplicated(walks[ep.instr_id]) == list(ep.path)
    assert np.mean(ndtw["ndtw"]) == pytest.approx(1.0) and np.mean(ndtw["shortest"]) < 0.8


def test_off_the_reference_the_choice_is_the_map_node_of_highest_ndtw(source, graphs):
    """Sampled rollouts of an untrained planner on R4R: at every state off the reference, the teacher's node is
    the allowed one whose walk (so far, then its known route) has the highest nDTW, by the metric's own code."""
    episodes = random.Random(1).sample(load_task("r4r", "val_seen", source, graphs), 8)
    policy = tiny_policy(_views, graphs)
    env, label = BatchEnv(graphs), Labeller(policy, episodes, graphs, "progress", 3.0, "ndtw")
    obs = env.reset(episodes)
    policy.reset(obs)
    rng, checked = random.Random(0), 0
    for _ in range(12):
        active = [o for o in obs if not o.done]
        if not active:
            break
        batch, target, _ = label(active)
        allowed = batch["node_allowed"].numpy()
        for i, o in enumerate(active):
            g, m, walk = graphs[o.scan], policy.maps[o.instr_id], label.walks.walks[o.instr_id]
            if label.walks.next_on_reference(o.instr_id) is not None or o.viewpoint == o.episode.goal:
                continue
            ref = label.refs[o.instr_id]
            scores = {k: episode_metrics(g.distances, walk + [g.node(v) for v in m.route(o.viewpoint, m.nodes[k])],
                                         ref)["ndtw"]
                      for k in range(len(m.nodes)) if allowed[i, k + 1] and m.nodes[k] != o.viewpoint}
            assert scores[int(target[i]) - 1] == pytest.approx(max(scores.values()), abs=1e-9)
            checked += 1
        obs = env.step([rng.choice(o.candidates).viewpoint_id if not o.done else None for o in obs])
    assert checked >= 20


def test_the_teacher_is_a_training_option():
    assert TrainConfig().rollout.teacher == "shortest" and RolloutConfig(teacher="ndtw").teacher == "ndtw"
    with pytest.raises(ValueError, match="teacher"):
        RolloutConfig(teacher="dtw")
    assert torch.is_tensor(imitation.teacher_forced(
        tiny_policy(_views, {"toy": LOOP}), [Episode("toy_0", "toy", 0, AROUND, 0.0, "walk around")], {"toy": LOOP},
        max_steps=6, variant="progress", d_max=3.0, teacher="ndtw").ce)
