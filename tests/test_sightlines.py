"""Objects in sight beyond the annotations' reach: the camera model's inverse, box sizes by depth, and the
sighted views of real viewpoints."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from conftest import make_graph
from stratxplore.data.objects import AnnotatedObject, load_objects
from stratxplore.env.tasks import load_task
from stratxplore.features.embeddings import make_embedder
from stratxplore.features.objects3d import CX, CY, FOCAL, ScanObjects, pixel_rays, view_pixels
from stratxplore.features.provider import ObjectObservations
from stratxplore.features.sightlines import MAX_DISTANCE, SightedObjects, metric_sizes, sighted_boxes


@given(st.integers(0, 35), st.floats(0, 639), st.floats(0, 479), st.floats(0.5, 20))
def test_a_point_on_a_pixels_ray_projects_back_to_that_pixel(view, u, v, depth):
    ray = pixel_rays(np.array([view]), np.array([u]), np.array([v]))[0]
    pu, pv, d = view_pixels(np.array([view]), ray * depth)
    assert d[0] > 0
    assert pu[0] == pytest.approx(u, abs=1e-6) and pv[0] == pytest.approx(v, abs=1e-6)


def test_a_box_shrinks_with_depth_and_lands_where_the_object_lies():
    camera = np.zeros(3)
    ahead = np.array([[0.0, 4.0, 0.0]])  # 4 m along heading 0, level with the camera
    (views, boxes), = sighted_boxes(camera, ahead, np.array([[1.0, 0.5]]))
    assert 12 in views and 18 not in views  # the level view facing it, not the one facing away
    x, y, w, h = boxes[list(views).index(12)]
    assert (x + w / 2, y + h / 2) == (pytest.approx(CX), pytest.approx(CY))
    assert (w, h) == (pytest.approx(FOCAL / 4), pytest.approx(FOCAL / 8))
    # 30 degrees to the right of view 12 it sits in view 13's centre column too
    assert 13 in views and 11 in views
    right = np.array([[4 * math.sin(math.radians(30)), 4 * math.cos(math.radians(30)), 0.0]])
    (views, boxes), = sighted_boxes(camera, right, np.array([[1.0, 0.5]]))
    x, _, w, _ = boxes[list(views).index(13)]
    assert x + w / 2 == pytest.approx(CX)


def test_an_objects_metric_size_is_its_pixel_size_times_depth_over_the_focal_length():
    graph = make_graph([(0, 0, 1.5), (0, -2, 1.5)], [(0, 1)])
    placed = ScanObjects("toy", ("7",), ("chair",), np.array([[0.0, 3.0, 1.5]]), np.array([0.0]), np.array([2]), 0)
    w, h = 100.0, 50.0
    box = np.array([[CX - w / 2, CY - h / 2, w, h]])
    listed = {"v0": [AnnotatedObject("7", "chair", np.array([12]), box)],  # 3 m deep
              "v1": [AnnotatedObject("7", "chair", np.array([12]), box * [1, 1, 0.6, 0.6])]}  # 5 m deep
    size = metric_sizes(graph, placed, listed)[0]
    assert size == pytest.approx(np.median([[w * 3 / FOCAL, h * 3 / FOCAL], [0.6 * w * 5 / FOCAL,
                                                                              0.6 * h * 5 / FOCAL]], axis=0))


@pytest.fixture(scope="module")
def sighted(source, graphs):
    observations = ObjectObservations(source, make_embedder("glove"))
    return observations, SightedObjects(source, graphs, observations.objects, observations.vocab.rows,
                                        observations.vocab.vectors)


@pytest.mark.slow
def test_sighted_views_add_objects_in_sight_and_keep_the_annotated_ones(sighted, source, graphs):
    observations, objects = sighted
    episodes = load_task("r2r", "val_unseen", source, graphs)[::50]
    added = 0
    for ep in episodes:
        graph = graphs[ep.scan]
        own = observations.objects.get((ep.scan, ep.start), [])
        found = objects.sightings(ep.scan, ep.start)
        assert [o.object_id for o in found[:len(own)]] == [o.object_id for o in own]
        camera = graph.positions[graph.node(ep.start)]
        placed = objects.scenes[ep.scan]
        for o in found[len(own):]:
            assert np.linalg.norm(placed.positions[placed.ids.index(o.object_id)] - camera) <= MAX_DISTANCE
            assert len(o.views) and (o.boxes[:, 2:] > 0).all()
        added += len(found) - len(own)
        # a view that held objects still holds them; coverage only grows
        assert (objects.views(ep.scan, ep.start)[:, -1] >= observations.views(ep.scan, ep.start)[:, -1] - 1e-6).all()
    assert added > 0


def test_the_first_moves_view_holds_an_object_far_more_often_with_objects_in_sight(sighted, source, graphs):
    observations, objects = sighted
    episodes = load_task("r2r", "val_unseen", source, graphs)[::3]
    annotated, in_sight = [], []
    for ep in episodes:
        graph = graphs[ep.scan]
        hop = next(h for h in graph.hops[graph.node(ep.start)] if h.target == graph.node(ep.path[1]))
        annotated.append(observations.views(ep.scan, ep.start)[hop.view, -1] > 0)
        in_sight.append(objects.views(ep.scan, ep.start)[hop.view, -1] > 0)
    print(f"\nthe view toward the first move holds an object in {np.mean(annotated):.3f} of {len(episodes)} "
          f"val_unseen episodes with the annotated objects, {np.mean(in_sight):.3f} with those in sight")
    assert np.mean(in_sight) > np.mean(annotated) + 0.3


@pytest.mark.slow
def test_a_viewpoint_nothing_is_listed_near_gets_its_annotations_only(source, graphs):
    # Every object is listed at some viewpoint: with max_distance 0 nothing in sight is near enough.
    observations = ObjectObservations(source, make_embedder("glove"))
    objects = SightedObjects(source, graphs, load_objects(source), observations.vocab.rows,
                             observations.vocab.vectors, max_distance=0.0)
    ep = load_task("r2r", "val_seen", source, graphs)[0]
    assert np.array_equal(objects.views(ep.scan, ep.start), observations.views(ep.scan, ep.start))


def test_the_annotations_list_an_object_only_near_the_viewpoint(sighted, graphs):
    observations, objects = sighted
    scans = sorted(graphs)[:10]
    far = []
    for (scan, vp), listed in observations.objects.items():
        if scan not in scans:
            continue
        placed, camera = objects.scenes[scan], graphs[scan].positions[graphs[scan].node(vp)]
        where = {oid: i for i, oid in enumerate(placed.ids)}
        far += [np.linalg.norm(placed.positions[where[o.object_id]] - camera)
                for o in listed if o.object_id in where]
    median, p90 = np.percentile(far, [50, 90])
    print(f"\nlisted objects on {len(scans)} scans: {len(far)}, median {median:.2f} m, 90th percentile {p90:.2f} m "
          "from the viewpoint that lists them")
    assert p90 < 3.0
