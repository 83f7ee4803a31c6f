"""The drop-in MatterSim: each behaviour the simulator documents, checked on the bundled graphs and a hand-made one."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from stratxplore.data.source import DataSource
from stratxplore.mattersim import SimState, Simulator, ViewPoint, shim_path
from stratxplore.mattersim.rng import MinstdRand0, uniform_int, uniform_real

SCAN = "17DRP5sb8fy"
START = "10c252c90fa24ef3b698c6f54d984c5c"
DEG = math.pi / 180


def make_sim(*, discretized=False, restricted=True, batch=1, width=640, height=480, vfov=60 * DEG,
             nav_graph_path=None) -> Simulator:
    sim = Simulator()
    if nav_graph_path:
        sim.setNavGraphPath(str(nav_graph_path))
    sim.setRenderingEnabled(False)
    sim.setDiscretizedViewingAngles(discretized)
    sim.setRestrictedNavigation(restricted)
    sim.setCameraResolution(width, height)
    sim.setCameraVFOV(vfov)
    sim.setBatchSize(batch)
    sim.initialize()
    return sim


@pytest.fixture(scope="module")
def records():
    return DataSource.resolve().read_json(f"connectivity/{SCAN}_connectivity.json")


def position(rec) -> np.ndarray:
    return np.array([rec["pose"][3], rec["pose"][7], rec["pose"][11]], dtype=np.float32).astype(float)


@pytest.fixture
def toy_graph(tmp_path):
    """Four records: v0 at the origin; v1 2 m ahead (+y); v2 1 m to the right (+x) and 0.5 m up; v3 straight above
    v0 (no horizontal direction); v4 excluded; v5 included but not unobstructed from v0."""
    points = [(0, 0, 0), (0, 2, 0), (1, 0, 0.5), (0, 0, 3), (0, -1, 0), (-1, 0, 0)]
    n = len(points)
    free = [[i != j and 4 not in (i, j) and 5 not in (i, j) for j in range(n)] for i in range(n)]
    recs = [{"image_id": f"v{i}", "pose": [1, 0, 0, x, 0, 1, 0, y, 0, 0, 1, z, 0, 0, 0, 1], "included": i != 4,
             "visible": free[i], "unobstructed": free[i], "height": 1.5} for i, (x, y, z) in enumerate(points)]
    (tmp_path / "toy_connectivity.json").write_text(json.dumps(recs))
    (tmp_path / "scans.txt").write_text("toy\n")
    return tmp_path


# Continuous motion.
def test_heading_wraps_across_zero_and_two_pi():
    sim = make_sim()
    sim.newEpisode([SCAN], [START], [0.1], [0.0])
    sim.makeAction([0], [-0.3], [0.0])
    assert sim.getState()[0].heading == pytest.approx(2 * math.pi - 0.2)
    sim.makeAction([0], [0.5], [0.0])
    assert sim.getState()[0].heading == pytest.approx(0.3)
    sim.newEpisode([SCAN], [START], [-7.0], [0.0])
    assert sim.getState()[0].heading == pytest.approx(-7.0 + 4 * math.pi)


def test_continuous_elevation_is_clamped_and_view_index_inactive():
    sim = make_sim()
    sim.newEpisode([SCAN], [START], [1.0], [2.0])
    state = sim.getState()[0]
    assert state.elevation == 0.94 and state.viewIndex == 0
    sim.makeAction([0], [0.0], [-5.0])
    assert sim.getState()[0].elevation == -0.94
    assert sim.setElevationLimits(-0.5, 0.4)
    sim.makeAction([0], [0.0], [3.0])
    assert sim.getState()[0].elevation == 0.4
    assert not sim.setElevationLimits(0.1, 0.4) and not sim.setElevationLimits(-0.5, 2.0)
    sim.makeAction([0], [0.7], [-0.2])
    assert sim.getState()[0].elevation == pytest.approx(0.2) and sim.getState()[0].viewIndex == 0


# Discretized motion.
def test_discretized_turns_one_step_by_sign_and_sets_view_index():
    sim = make_sim(discretized=True)
    sim.newEpisode([SCAN], [START], [0.27], [-0.4])  # snaps: lround(0.27 / 30 deg) = 1, -0.4 < -15 deg
    state = sim.getState()[0]
    assert (state.heading, state.elevation, state.viewIndex) == (pytest.approx(30 * DEG), pytest.approx(-30 * DEG), 1)
    for change, step in [(1.0, 2), (0.001, 3), (-2.5, 2), (0.0, 2)]:
        sim.makeAction([0], [change], [0.0])
        state = sim.getState()[0]
        assert state.heading == pytest.approx(step * 30 * DEG) and state.viewIndex == step
    for change, level in [(5.0, 1), (0.1, 2), (0.1, 2), (-0.1, 1), (-9.0, 0), (-9.0, 0)]:
        sim.makeAction([0], [0.0], [change])
        state = sim.getState()[0]
        assert state.elevation == pytest.approx((level - 1) * 30 * DEG)
        assert state.viewIndex == 12 * level + 2


def test_discretized_heading_wraps_to_step_zero():
    sim = make_sim(discretized=True)
    sim.newEpisode([SCAN], [START], [2 * math.pi - 0.01], [0.0])
    assert sim.getState()[0].viewIndex == 12
    sim.makeAction([0], [-1.0], [0.0])
    assert sim.getState()[0].viewIndex == 23
    sim.makeAction([0], [1.0], [0.0])
    assert sim.getState()[0].heading == 0.0 and sim.getState()[0].viewIndex == 12


def test_duet_candidate_sweep_visits_the_36_views_in_order():
    sim = make_sim(discretized=True)
    for ix in range(36):
        if ix == 0:
            sim.newEpisode([SCAN], [START], [0], [math.radians(-30)])
        else:
            sim.makeAction([0], [1.0], [1.0 if ix % 12 == 0 else 0])
        state = sim.getState()[0]
        assert state.viewIndex == ix and state.step == ix


# Robot-relative coordinates and the candidates.
@pytest.mark.parametrize("heading,elevation", [(0.0, 0.0), (2.0, 0.3), (4.5, -0.5)])
def test_relative_coordinates_reproduce_positions(heading, elevation):
    sim = make_sim(restricted=False)
    sim.newEpisode([SCAN], [START], [heading], [elevation])
    state = sim.getState()[0]
    here = state.location
    assert state.navigableLocations[0] is here
    assert (here.rel_heading, here.rel_elevation, here.rel_distance) == (0.0, 0.0, 0.0)
    for loc in state.navigableLocations[1:]:
        h, e, d = state.heading + loc.rel_heading, state.elevation + loc.rel_elevation, loc.rel_distance
        offset = (d * math.cos(e) * math.sin(h), d * math.cos(e) * math.cos(h), d * math.sin(e))
        assert (here.x + offset[0], here.y + offset[1], here.z + offset[2]) == pytest.approx((loc.x, loc.y, loc.z),
                                                                                             abs=1e-6)
        assert -math.pi <= loc.rel_heading <= math.pi
    angular = [math.hypot(v.rel_heading, v.rel_elevation) for v in state.navigableLocations]
    assert angular == sorted(angular)


@pytest.mark.parametrize("vfov,width,height", [(60 * DEG, 640, 480), (0.8, 320, 240), (30 * DEG, 200, 400)])
def test_navigable_locations_are_the_unobstructed_viewpoints_in_the_field_of_view(records, vfov, width, height):
    """Independent of the implementation: every included record, every heading step, against numpy on the raw JSON."""
    sim = make_sim(vfov=vfov, width=width, height=height)
    cos_half = math.cos(vfov * width / height / 2)
    pos = np.array([position(r) for r in records])
    for ix, rec in enumerate(records):
        if not rec["included"]:
            continue
        for heading in np.arange(0, 2 * math.pi, math.pi / 5):
            sim.newEpisode([SCAN], [rec["image_id"]], [heading], [0.3])
            got = {v.viewpointId for v in sim.getState()[0].navigableLocations[1:]}
            offset = pos - pos[ix]
            flat = offset[:, :2] / np.linalg.norm(offset[:, :2], axis=1, keepdims=True).clip(1e-12)
            cosine = flat @ np.array([math.sin(heading), math.cos(heading)])
            want = {r["image_id"] for j, r in enumerate(records)
                    if j != ix and r["included"] and rec["unobstructed"][j] and cosine[j] >= cos_half}
            assert got == want, (rec["image_id"], heading)


def test_unrestricted_navigation_lists_every_neighbour_and_agrees_with_the_graph(graphs):
    graph = graphs[SCAN]
    sim = make_sim(restricted=False)
    for node, vid in enumerate(graph.ids):
        sim.newEpisode([SCAN], [vid], [1.0], [0.0])
        got = {v.viewpointId: v for v in sim.getState()[0].navigableLocations[1:]}
        assert set(got) == {graph.ids[j] for j in graph.neighbours[node]}
        for hop in graph.hops[node]:  # the project's geometry (float64 positions), to float32 precision
            v = got[graph.ids[hop.target]]
            assert v.rel_distance == pytest.approx(hop.distance, abs=1e-5)
            assert math.remainder(v.rel_heading - (hop.heading - 1.0), 2 * math.pi) == pytest.approx(0, abs=1e-5)


def test_field_of_view_follows_camera_settings_after_initialize():
    sim = make_sim(vfov=10 * DEG, width=100, height=100)
    sim.newEpisode([SCAN], [START], [0.0], [0.0])
    narrow = len(sim.getState()[0].navigableLocations)
    sim.setCameraVFOV(170 * DEG)
    sim.setCameraResolution(200, 100)  # hfov 340 degrees: everything but what lies behind
    sim.makeAction([0], [0.0], [0.0])
    assert len(sim.getState()[0].navigableLocations) > narrow


def test_moving_to_a_location_zeroes_its_relative_fields_and_counts_steps():
    sim = make_sim(restricted=False)
    sim.newEpisode([SCAN], [START], [0.0], [0.0])
    target = sim.getState()[0].navigableLocations[1]
    assert target.rel_distance > 0
    sim.makeAction([1], [0.0], [0.0])
    state = sim.getState()[0]
    assert state.step == 1 and state.location.viewpointId == target.viewpointId and state.location.ix == target.ix
    assert (state.location.rel_heading, state.location.rel_elevation, state.location.rel_distance) == (0, 0, 0)
    assert (state.location.x, state.location.y, state.location.z) == (target.x, target.y, target.z)


def test_hand_made_graph_excluded_blocked_and_vertical_neighbours(toy_graph):
    sim = make_sim(restricted=False, nav_graph_path=toy_graph)
    sim.newEpisode(["toy"], ["v0"], [0.0], [0.0])
    state = sim.getState()[0]
    by_id = {v.viewpointId: v for v in state.navigableLocations}
    assert set(by_id) == {"v0", "v1", "v2", "v3"}  # v4 excluded, v5 obstructed
    assert [v.viewpointId for v in state.navigableLocations][:2] == ["v0", "v1"]  # straight ahead first
    assert by_id["v2"].rel_heading == pytest.approx(math.pi / 2)
    assert by_id["v2"].rel_elevation == pytest.approx(math.atan2(0.5, 1.0))
    assert by_id["v3"].rel_elevation == pytest.approx(math.pi / 2) and by_id["v3"].rel_distance == 3.0
    assert by_id["v2"].ix == 2 and by_id["v3"].ix == 3
    restricted = make_sim(restricted=True, nav_graph_path=toy_graph, vfov=90 * DEG, width=100, height=100)
    restricted.newEpisode(["toy"], ["v0"], [0.0], [0.0])
    # Straight above has no horizontal direction: never inside the field of view, as in the simulator.
    assert [v.viewpointId for v in restricted.getState()[0].navigableLocations] == ["v0", "v1"]
    with pytest.raises(ValueError, match="excluded"):
        sim.newEpisode(["toy"], ["v4"], [0.0], [0.0])


# Batches.
def test_a_batch_of_several_scans(graphs):
    scans = ["17DRP5sb8fy", "1LXtFkjw3qL", "2azQ1b91cZZ"]
    starts = [graphs[s].ids[3] for s in scans]
    sim = make_sim(discretized=True, batch=3)
    sim.newEpisode(scans, starts, [0.0, 1.0, 2.0], [0.0, 0.3, -0.3])
    states = sim.getState()
    assert [s.scanId for s in states] == scans and [s.location.viewpointId for s in states] == starts
    assert [s.viewIndex for s in states] == [12, 26, 4]
    moves = [1 if len(s.navigableLocations) > 1 else 0 for s in states]
    sim.makeAction(moves, [1.0, 0.0, -1.0], [0.0, 0.0, 0.0])
    after = sim.getState()
    for before, now, k in zip(states, after, moves):
        assert now.location.viewpointId == before.navigableLocations[k].viewpointId and now.step == 1
    assert [s.viewIndex % 12 for s in after] == [1, 2, 3]


def test_states_are_read_only_snapshots():
    sim = make_sim()
    sim.newEpisode([SCAN], [START], [0.0], [0.0])
    state = sim.getState()[0]
    with pytest.raises(AttributeError):
        state.heading = 1.0
    with pytest.raises(AttributeError):
        state.location.rel_heading = 1.0
    assert isinstance(state, SimState) and isinstance(state.location, ViewPoint)
    sim.makeAction([0], [0.5], [0.0])
    assert state.heading == 0.0 and sim.getState()[0].heading == 0.5


def test_images_are_the_black_buffers_of_the_simulator_without_rendering():
    sim = make_sim(width=64, height=48)
    sim.newEpisode([SCAN], [START], [0.0], [0.0])
    state = sim.getState()[0]
    rgb, depth = np.array(state.rgb, copy=False), np.array(state.depth, copy=False)
    assert rgb.shape == (48, 64, 3) and rgb.dtype == np.uint8 and not rgb.any()
    assert depth.shape == (48, 64, 1) and depth.dtype == np.uint16 and not depth.any()


# Random episodes: the C++ simulator's generators, step for step.
def test_random_numbers_match_libstdcxx():
    g = MinstdRand0()
    for _ in range(9999):
        g()
    assert g() == 1043618065  # the C++ standard's check value for minstd_rand0
    # Printed by a g++ 13 program: uniform_real_distribution<double>(0, 2 pi) on a default_random_engine, and
    # uniform_int_distribution<int>(0, n - 1) on engines seeded 1, 7 and -3.
    g = MinstdRand0()
    assert [uniform_real(g, 0.0, 2 * math.pi) for _ in range(4)] == [
        0.82647629525908806, 2.8817837706642719, 1.3757611416822468, 4.2654328137877071]
    for seed, want in [(1, [0, 15, 3]), (7, [0, 107, 1]), (-3, [0, 15, 3])]:
        g = MinstdRand0(seed)
        assert [uniform_int(g, 0, n - 1) for n in (30, 117, 5)] == want


def test_new_random_episode_is_seeded_and_starts_at_included_viewpoints(records):
    def starts(seed):
        sim = Simulator()
        sim.setRenderingEnabled(False)
        sim.setBatchSize(3)
        sim.setSeed(seed)
        sim.initialize()
        sim.newRandomEpisode([SCAN] * 3)
        return sim.getState()

    states = starts(5)
    included = {r["image_id"] for r in records if r["included"]}
    assert all(s.location.viewpointId in included and s.elevation == 0.0 for s in states)
    assert [s.heading for s in states] == [0.82647629525908806, 2.8817837706642719, 1.3757611416822468]
    assert [s.location.viewpointId for s in starts(5)] == [s.location.viewpointId for s in states]
    g = MinstdRand0(5)
    assert states[0].location.ix >= uniform_int(g, 0, len(records) - 1)


# Errors, as the simulator raises them.
def test_rendering_and_depth_are_a_clear_error():
    sim = Simulator()  # rendering is on by default, as in the simulator
    with pytest.raises(RuntimeError, match="setRenderingEnabled\\(False\\)"):
        sim.initialize()
    sim.setRenderingEnabled(False)
    sim.setDepthEnabled(True)
    with pytest.raises(RuntimeError, match="depth rendering is not available"):
        sim.initialize()
    with pytest.raises(RuntimeError, match="rendering"):
        Simulator().newEpisode([SCAN], [START], [0.0], [0.0])  # newEpisode initializes first


def test_unknown_scans_viewpoints_and_paths(tmp_path):
    sim = make_sim()
    with pytest.raises(IndexError, match="unknown scanId"):
        sim.newEpisode(["noSuchScan"], [START], [0.0], [0.0])
    with pytest.raises(ValueError, match="Could not find viewpointId: nope"):
        sim.newEpisode([SCAN], ["nope"], [0.0], [0.0])
    with pytest.raises(ValueError, match="Could not open list of scans at: .*scans.txt"):
        make_sim(nav_graph_path=tmp_path)


def test_actions_before_initialize_and_bad_indices():
    sim = Simulator()
    sim.setRenderingEnabled(False)
    assert sim.getState() == []
    with pytest.raises(RuntimeError, match="newEpisode must be called before makeAction"):
        sim.makeAction([0], [0.0], [0.0])
    sim.initialize()
    blank = sim.getState()  # initialized, no episode yet: one blank state per agent
    assert len(blank) == 1 and blank[0].location is None and blank[0].navigableLocations == []
    with pytest.raises(ValueError, match="Invalid action index: 0 in environment 0 of 1 \\(call newEpisode"):
        sim.makeAction([0], [0.0], [0.0])
    sim.newEpisode([SCAN], [START], [0.0], [0.0])
    n = len(sim.getState()[0].navigableLocations)
    with pytest.raises(ValueError, match=f"Invalid action index: {n} in environment 0 of 1"):
        sim.makeAction([n], [0.0], [0.0])
    with pytest.raises(TypeError):
        sim.makeAction([-1], [0.0], [0.0])
    with pytest.raises(TypeError):
        sim.makeAction([1.0], [0.0], [0.0])
    assert sim.getState()[0].step == 0


def test_an_invalid_index_moves_no_agent_of_the_batch():
    sim = make_sim(batch=2, restricted=False)
    sim.newEpisode([SCAN, SCAN], [START, START], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match="environment 1 of 2"):
        sim.makeAction([1, 99], [0.0, 0.0], [0.0, 0.0])
    assert [s.step for s in sim.getState()] == [0, 0]
    with pytest.raises(IndexError, match="headings has 1 entries"):
        sim.newEpisode([SCAN, SCAN], [START, START], [0.0], [0.0, 0.0])


def test_setters_after_initialize_are_ignored_as_in_the_simulator():
    sim = make_sim(discretized=False)
    sim.setDiscretizedViewingAngles(True)
    sim.setBatchSize(4)
    sim.newEpisode([SCAN], [START], [0.1], [0.0])
    assert len(sim.getState()) == 1 and sim.getState()[0].heading == 0.1


# Unchanged code: ``import MatterSim`` through ``stratxplore mattersim-path``.
@pytest.mark.slow
def test_mattersim_path_runs_unchanged_code_in_a_subprocess(tmp_path):
    cli = [sys.executable, "-m", "stratxplore.cli"]
    folder = subprocess.run(cli + ["mattersim-path"], capture_output=True, text=True, check=True).stdout.strip()
    assert folder == str(shim_path()) and os.path.isfile(os.path.join(folder, "MatterSim.py"))
    script = tmp_path / "their_script.py"
    script.write_text(
        "import math\nimport MatterSim\n"
        "sim = MatterSim.Simulator()\nsim.setRenderingEnabled(False)\nsim.setDiscretizedViewingAngles(True)\n"
        "sim.setCameraResolution(640, 480)\nsim.setCameraVFOV(math.radians(60))\nsim.initialize()\n"
        f"sim.newEpisode(['{SCAN}'], ['{START}'], [0], [0])\nsim.makeAction([0], [1.0], [0])\n"
        "state = sim.getState()[0]\nprint(MatterSim.__name__, state.viewIndex, state.location.viewpointId)\n")
    env = dict(os.environ, PYTHONPATH=folder)
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["MatterSim", "13", START]


def test_nothing_is_installed_under_the_name_mattersim():
    import importlib.util

    spec = importlib.util.find_spec("MatterSim")
    assert spec is None or "stratxplore" not in (spec.origin or ""), "stratxplore must never shadow a real build"


def test_states_are_copies_and_bad_angles_and_sizes_are_named():
    sim = make_sim(restricted=False)  # every neighbour navigable, whatever the heading
    sim.newEpisode([SCAN], [START], [0.0], [0.0])
    state = sim.getState()[0]
    before = [loc.viewpointId for loc in state.navigableLocations]
    state.navigableLocations.reverse()  # the caller's copy only, as the C++ binding's
    assert [loc.viewpointId for loc in sim.getState()[0].navigableLocations] == before
    sim.makeAction([1], [0.0], [0.0])
    assert sim.getState()[0].location.viewpointId == before[1]
    with pytest.raises(ValueError, match=r"headings\[0\] must be a finite number"):
        sim.newEpisode([SCAN], [START], [math.nan], [0.0])
    with pytest.raises(ValueError, match=r"elevation\[0\] must be a finite number"):
        sim.makeAction([0], [0.0], [math.inf])
    with pytest.raises(ValueError, match="setCameraResolution needs a positive width and height"):
        sim.setCameraResolution(0, 0)
    with pytest.raises(ValueError, match="setCameraVFOV"):
        sim.setCameraVFOV(math.nan)
