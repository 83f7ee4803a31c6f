"""Object placement: exact on a generated scene, and the residuals on real scans."""

import math

import numpy as np
import pytest

from conftest import make_graph
from stratxplore.data.objects import AnnotatedObject
from stratxplore.env.geometry import VIEW_ELEVATIONS, VIEW_HEADINGS, closest_view
from stratxplore.features.bev import BEVBuilder, BEVConfig, polar_grid
from stratxplore.features.objects3d import CX, CY, FOCAL, intersect_rays, pixel_rays, place_objects, placement_report
from stratxplore.features.scene import SceneObjects


def project(camera, point):
    """(view, u, v) of a world point in the view whose centre is closest to it: the inverse of pixel_rays."""
    d = np.asarray(point, float) - camera
    view = int(closest_view(math.atan2(d[0], d[1]), math.atan2(d[2], math.hypot(d[0], d[1]))))
    h, e = VIEW_HEADINGS[view], VIEW_ELEVATIONS[view]
    fwd = np.array([math.sin(h) * math.cos(e), math.cos(h) * math.cos(e), math.sin(e)])
    right = np.array([math.cos(h), -math.sin(h), 0])
    up = np.cross(right, fwd)
    z = d @ fwd
    return view, CX + FOCAL * (d @ right) / z, CY - FOCAL * (d @ up) / z


CAMERAS = [(0, 0, 1.5), (3, 0, 1.5), (0, 4, 1.6), (3, 4, 1.4)]  # heights above a floor at z = 0


@pytest.fixture
def scene():
    return make_graph(CAMERAS, [(0, 1), (1, 3), (3, 2), (2, 0)], scan="gen")


def test_pixel_rays_invert_the_projection():
    rng = np.random.default_rng(1)
    for point in rng.uniform(-5, 5, (50, 3)):
        view, u, v = project(np.zeros(3), point)
        ray = pixel_rays(np.array([view]), np.array([u]), np.array([v]))[0]
        assert np.allclose(ray, point / np.linalg.norm(point), atol=1e-9)


def test_multi_view_objects_are_recovered_within_a_centimetre(scene):
    truth = {"1": (1.2, 2.1, 0.9), "2": (-1.5, 1.0, 2.2), "3": (2.0, 6.0, 0.3)}
    objects = {}
    for cam, vp in zip(CAMERAS, scene.ids):
        objs = []
        for oid, point in truth.items():
            view, u, v = project(np.array(cam, float), point)
            objs.append(AnnotatedObject(oid, f"thing {oid}", np.array([view]), np.array([[u - 15, v - 10, 30, 20]])))
        objects[vp] = objs
    placed = place_objects(scene, objects)
    assert placed.ids == ("1", "2", "3") and placed.dropped == 0
    for oid, point, residual in zip(placed.ids, placed.positions, placed.residuals):
        assert np.linalg.norm(point - truth[oid]) < 0.01 and residual < 1e-6
    assert placed.viewpoints.tolist() == [4, 4, 4]


def test_single_view_objects_land_on_the_floor(scene):
    floor_point = (1.0, 2.5, 0.0)  # camera 0 sits 1.5 m above the floor at z = 0
    view, u, v = project(np.array(CAMERAS[0], float), floor_point)
    box = np.array([[u - 20, v - 40, 40, 40]])  # bottom centre at the floor contact
    placed = place_objects(scene, {scene.ids[0]: [AnnotatedObject("7", "chair", np.array([view]), box)]})
    assert np.linalg.norm(placed.positions[0] - floor_point) < 0.01 and math.isnan(placed.residuals[0])
    # A box whose bottom is above the horizon cannot meet the floor: dropped and counted.
    up_box = np.array([[300, 100, 40, 20]])
    dropped = place_objects(scene, {scene.ids[0]: [AnnotatedObject("8", "lamp", np.array([12]), up_box)]})
    assert dropped.ids == () and dropped.dropped == 1


def test_parallel_rays_do_not_fix_a_point():
    assert intersect_rays(np.array([[0, 0, 0], [1, 0, 0.0]]), np.array([[0, 1, 0], [0, 1, 0.0]])) is None


def test_real_residuals(source, graphs):
    scenes = SceneObjects(source, graphs)
    report = placement_report([scenes[s] for s in ("17DRP5sb8fy", "2azQ1b91cZZ", "8WUmhLawc2A", "zsNo4HB9uLZ",
                                                   "Z6MFQCViBuw")])
    # The data's own check: median about 2 cm, 90th percentile about 10 cm.
    assert report["residual_median_m"] < 0.04 and report["residual_p90_m"] < 0.15
    assert report["placed"] > 10 * report["dropped"]


def test_bev_grid_rotates_with_the_agent(scene):
    objects = place_objects(scene, {})  # no annotations: build a ScanObjects by hand below
    objects = type(objects)("gen", ("a", "b", "c"), ("x", "y", "z"),
                            np.array([[0.0, 2.0, 0.5], [1.0, 0.0, 0.5], [0.0, 2.0, 5.0]]),
                            np.zeros(3), np.ones(3, int), 0)
    vectors = np.eye(3, dtype=np.float32)
    bev = BEVBuilder(scene, objects, vectors, BEVConfig())
    north = bev.build(0, 0.0)  # facing +y: "a" 2 m ahead, "b" 1 m to the right; "c" is a storey up
    assert north.counts[10 - 4, 10] == 1 and north.counts[10, 10 + 2] == 1 and north.counts.sum() == 2
    assert north.features[10 - 4, 10].tolist() == [1, 0, 0]
    east = bev.build(0, math.pi / 2)  # facing +x: "b" is ahead, "a" on the left
    assert east.counts[10 - 2, 10] == 1 and east.counts[10, 10 - 4] == 1
    # Neighbours of node 0: node 1 (3 m east) and node 2 (4 m north).
    assert north.navigable[10, 10 + 6] == 1 and north.navigable[10 - 8, 10] == 1
    assert north.candidate_cells == {1: 10 * 21 + 16, 2: 2 * 21 + 10}


def test_polar_grid():
    polar = polar_grid(BEVConfig())
    assert polar[10, 10].tolist() == [0, 0]
    assert polar[0, 10, 0] == pytest.approx(1) and polar[0, 10, 1] == pytest.approx(0)  # straight ahead
    assert polar[10, 20, 1] == pytest.approx(0.5) and polar[10, 0, 1] == pytest.approx(-0.5)  # right, left
