"""The Matterport3D simulator's angle and view conventions (all angles in radians).

Heading is measured clockwise from +y (turning right is positive), so the heading toward an offset
(dx, dy) is ``atan2(dx, dy)``. A panorama has 36 views, ``view_index = 12 * level + step``: ``level`` 0/1/2 looks
at elevation -30/0/+30 degrees and ``step`` 0..11 at heading 0, 30, ..., 330 degrees.
"""

import math

import numpy as np

VIEWS = 36
HEADING_COUNT = 12
VIEW_ANGLE = math.pi / 6  # 30 degrees between neighbouring views, in heading and in elevation
TWO_PI = 2 * math.pi

# Centre direction of every view: (36,) headings in [0, 2pi) and elevations in {-30, 0, 30} degrees.
VIEW_HEADINGS = (np.arange(VIEWS) % HEADING_COUNT) * VIEW_ANGLE
VIEW_ELEVATIONS = (np.arange(VIEWS) // HEADING_COUNT - 1) * VIEW_ANGLE


def wrap_angle(angle):
    """Wrap to [-pi, pi). Works on floats and arrays."""
    return (angle + math.pi) % TWO_PI - math.pi


def normalize_heading(heading: float) -> float:
    """Wrap to [0, 2pi), as the simulator stores headings."""
    return heading % TWO_PI


def direction(offset) -> tuple[float, float]:
    """(heading, elevation) of a 3-D offset (dx, dy, dz) in the world frame; heading in [-pi, pi]."""
    dx, dy, dz = offset
    return math.atan2(dx, dy), math.atan2(dz, math.hypot(dx, dy))


def view_index(heading: float, elevation: float) -> int:
    """The simulator's discretised view index of an agent pose: nearest heading step, nearest elevation level.

    Heading snaps to the nearest multiple of 30 degrees (330+15 wraps to step 0); elevation below -15 degrees
    is level 0, above +15 degrees level 2, otherwise level 1 (the simulator's own rule).
    """
    step = round(normalize_heading(heading) / VIEW_ANGLE) % HEADING_COUNT
    level = 0 if elevation < -VIEW_ANGLE / 2 else 2 if elevation > VIEW_ANGLE / 2 else 1
    return HEADING_COUNT * level + step


def closest_view(heading, elevation):
    """Index of the view whose centre is angularly closest to a world-frame direction (arrays broadcast).

    "Closest" is the distance ``hypot(wrap(heading - view_heading), elevation - view_elevation)`` that the
    standard candidate tooling minimises over the 36 views; ties go to the lower index.
    """
    heading = np.asarray(heading, dtype=np.float64)[..., None]
    elevation = np.asarray(elevation, dtype=np.float64)[..., None]
    dist = np.hypot(wrap_angle(heading - VIEW_HEADINGS), elevation - VIEW_ELEVATIONS)
    return np.argmin(dist, axis=-1)
