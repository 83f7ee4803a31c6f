"""The simulator's conventions, checked against values worked out by hand from real poses."""

import math

import pytest

from stratxplore.env.geometry import closest_view, direction, view_index, wrap_angle

DEG = math.pi / 180


def test_wrap_angle_is_half_open():
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(1.5 * math.pi) == pytest.approx(-0.5 * math.pi)
    assert wrap_angle(-1.5 * math.pi) == pytest.approx(0.5 * math.pi)
    assert wrap_angle(0.25) == pytest.approx(0.25)


def test_heading_is_clockwise_from_plus_y():
    assert direction((0, 1, 0))[0] == pytest.approx(0)
    assert direction((1, 0, 0))[0] == pytest.approx(math.pi / 2)  # east is a right turn
    assert direction((-1, 0, 0))[0] == pytest.approx(-math.pi / 2)
    assert direction((1, 0, 1))[1] == pytest.approx(math.pi / 4)


@pytest.mark.parametrize("heading_deg, elevation_deg, expected", [
    (0, 0, 12), (14.9, 0, 12), (15.1, 0, 13), (344.9, 0, 23), (345.1, 0, 12), (359.9, 0, 12), (-10, 0, 12),
    (30, -14.9, 13), (30, -15.1, 1), (30, 15.1, 25), (330, 30, 35), (0, -30, 0),
])
def test_agent_view_index_boundaries(heading_deg, elevation_deg, expected):
    assert view_index(heading_deg * DEG, elevation_deg * DEG) == expected


@pytest.mark.parametrize("heading_deg, elevation_deg, expected", [
    (0, 0, 12), (14.9, 0, 12), (15.1, 0, 13), (-14.9, 0, 12), (-15.1, 0, 23), (179.9, 0, 18), (-179.9, 0, 18),
    (90, -16, 3), (90, -14, 15), (270, 44, 33), (0, -80, 0),
])
def test_candidate_view_is_the_closest_centre(heading_deg, elevation_deg, expected):
    assert int(closest_view(heading_deg * DEG, elevation_deg * DEG)) == expected


def test_real_pose_neighbour(graphs):
    # 17DRP5sb8fy: from 10c252c9... at (-5.48891, 1.4484, 1.53509) to 6800f98e... at (-6.38498, 2.09479, 0.687292).
    # By hand: (dx, dy, dz) = (-0.89607, 0.64639, -0.847798); heading = -atan(0.89607 / 0.64639) = -0.94588 rad
    # (-54.19 deg, i.e. 305.8 deg, nearest step 10 at 300 deg); elevation = -atan(0.847798 / 1.10487) = -0.65449
    # rad (-37.5 deg, level 0); view 12 * 0 + 10 = 10; distance sqrt(0.80294 + 0.41782 + 0.71876) = 1.39267 m.
    g = graphs["17DRP5sb8fy"]
    hop = next(h for h in g.hops[g.node("10c252c90fa24ef3b698c6f54d984c5c")]
               if g.ids[h.target] == "6800f98e9e67463e9928a4253253bc2f")
    assert hop.heading == pytest.approx(-0.94588, abs=1e-5)
    assert hop.elevation == pytest.approx(-0.65449, abs=1e-5)
    assert hop.distance == pytest.approx(1.39267, abs=1e-5)
    assert hop.view == 10
