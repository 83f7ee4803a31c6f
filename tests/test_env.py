import math

import pytest

from stratxplore.data.r2r import Episode
from stratxplore.env import BatchEnv, Simulator

DEG = math.pi / 180
SCAN, START = "17DRP5sb8fy", "10c252c90fa24ef3b698c6f54d984c5c"
WEST = "0f37bd0737e349de9d536263a4bdd60d"
NORTHWEST_DOWN = "6800f98e9e67463e9928a4253253bc2f"
EAST = "77a1a11978b04e9cbf74914c98578ab8"


def test_simulator_state_fields_and_field_of_view(graphs):
    sim = Simulator(graphs)
    sim.new_episode(SCAN, START, heading=270 * DEG, elevation=0.0)  # facing -x (west)
    state = sim.get_state()
    assert state.scan_id == SCAN and state.step == 0 and state.view_index == 21
    assert state.navigable_locations[0].viewpoint_id == START == state.location.viewpoint_id
    ids = [v.viewpoint_id for v in state.navigable_locations[1:]]
    # West (-94.2 deg) is 4 deg off-centre; north-west (-54.2 deg) is 36 deg off, inside the 40 deg half-FOV;
    # east is behind the camera.
    assert ids == [WEST, NORTHWEST_DOWN]
    west = state.navigable_locations[1]
    assert west.rel_heading == pytest.approx(-1.6444408586527575 + 2 * math.pi - 270 * DEG)
    assert west.rel_distance == pytest.approx(0.93564, abs=1e-5) and west.view_index == 21


def test_panoramic_candidates_and_moves(graphs):
    sim = Simulator(graphs, restrict_to_view=False)
    sim.new_episode(SCAN, START, heading=0.0, elevation=0.0)
    nav = sim.get_state().navigable_locations
    assert {v.viewpoint_id for v in nav[1:]} == {WEST, NORTHWEST_DOWN, EAST}
    # Sorted by angular distance from the view direction (north): north-west first.
    assert nav[1].viewpoint_id == NORTHWEST_DOWN
    sim.make_action(1, heading=-0.01)  # one discrete step left, whatever the magnitude
    state = sim.get_state()
    assert state.location.viewpoint_id == NORTHWEST_DOWN and state.step == 1
    assert state.heading == pytest.approx(330 * DEG) and state.view_index == 23
    with pytest.raises(IndexError):
        sim.make_action(len(state.navigable_locations))


def test_heading_wraps_around(graphs):
    sim = Simulator(graphs)
    sim.new_episode(SCAN, START, heading=330 * DEG, elevation=0.0)
    sim.make_action(0, heading=1.0)
    assert sim.get_state().heading == pytest.approx(0.0) and sim.get_state().view_index == 12
    sim.make_action(0, elevation=-1.0)
    assert sim.get_state().elevation == pytest.approx(-30 * DEG) and sim.get_state().view_index == 0


def test_unknown_scan_and_viewpoint(graphs):
    sim = Simulator(graphs)
    with pytest.raises(KeyError, match="unknown scan"):
        sim.new_episode("nope", START, 0, 0)
    with pytest.raises(KeyError, match="not an included viewpoint"):
        sim.new_episode(SCAN, "nope", 0, 0)


def _episode(graphs, goal):
    return Episode("1_0", SCAN, 1, (START, goal), 0.0, "walk", 1.0)


def test_batch_env_walks_shortest_paths_and_records_every_node(graphs):
    g = graphs[SCAN]
    far = max(g.ids, key=lambda v: len(g.path(START, v)))
    env = BatchEnv(graphs)
    obs = env.reset([_episode(graphs, far)])
    assert {c.viewpoint_id for c in obs[0].candidates} == {WEST, NORTHWEST_DOWN, EAST}
    obs = env.step([far])
    assert obs[0].viewpoint == far and obs[0].step == 1
    traj = env.trajectories()[0]["trajectory"]
    assert [t[0] for t in traj] == g.path(START, far) and len(traj) > 3
    env.step([None])
    assert env.done
    env.step([EAST])  # ignored once done
    assert env.trajectories()[0]["trajectory"] == traj


def test_batch_env_turns_toward_the_candidate_view(graphs):
    env = BatchEnv(graphs)
    env.reset([_episode(graphs, EAST)])
    obs = env.step([NORTHWEST_DOWN])[0]
    assert obs.heading == pytest.approx(300 * DEG) and obs.elevation == pytest.approx(-30 * DEG)
    assert obs.view_index == 10


def test_batch_env_bad_actions(graphs):
    env = BatchEnv(graphs)
    env.reset([_episode(graphs, EAST)])
    with pytest.raises(KeyError, match="not a viewpoint"):
        env.step(["nope"])
    with pytest.raises(ValueError, match="actions for 1 episodes"):
        env.step([None, None])


def test_batch_env_follows_a_route_and_rejects_jumps(graphs):
    g = graphs[SCAN]
    env = BatchEnv(graphs)
    env.reset([_episode(graphs, EAST)])
    route = [EAST, START, WEST]
    obs = env.step([route])[0]
    assert obs.viewpoint == WEST and obs.step == 1
    assert [t[0] for t in env.trajectories()[0]["trajectory"]] == [START] + route
    far = next(v for v in g.ids if g.node(v) not in g.adjacent[g.node(WEST)] and v != WEST)
    with pytest.raises(ValueError, match="route jumps from"):
        env.step([[far]])
