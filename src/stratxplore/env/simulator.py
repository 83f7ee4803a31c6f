"""A drop-in for the Matterport3D simulator's navigation (``MatterSim.Simulator``), without rendering.

The semantics follow the simulator: ``navigable_locations[0]`` is the current viewpoint, the others are the
navigable neighbours inside the camera's horizontal field of view (``restrict_to_view=True``, as the simulator
does) or all of them (``False``, the panoramic action space of modern agents), sorted by
``hypot(rel_heading, rel_elevation)``. With ``discretize_views`` (R2R's setting) headings snap to multiples
of 30 degrees, elevations to -30/0/+30 degrees, and ``make_action`` turns by one step in the sign's direction.

    sim = Simulator(GraphStore(DataSource.resolve()))
    sim.new_episode("17DRP5sb8fy", "10c252c90fa24ef3b698c6f54d984c5c", heading=0.0, elevation=0.0)
    state = sim.get_state()
    sim.make_action(1)  # move to the first navigable neighbour
"""

import math
from collections.abc import Mapping
from dataclasses import dataclass

from .geometry import HEADING_COUNT, TWO_PI, VIEW_ANGLE, normalize_heading, view_index, wrap_angle
from .graph import NavGraph


@dataclass(frozen=True, slots=True)
class Viewpoint:
    """A viewpoint as the agent sees it (the simulator's ``Viewpoint``), relative to its pose."""

    viewpoint_id: str
    ix: int  # node index in the scan's graph
    point: tuple[float, float, float]
    rel_heading: float  # in [-pi, pi), clockwise positive
    rel_elevation: float
    rel_distance: float
    view_index: int  # the view (0..35, world frame) whose centre is closest to this viewpoint


@dataclass(frozen=True, slots=True)
class SimState:
    scan_id: str
    step: int
    location: Viewpoint
    heading: float  # [0, 2pi)
    elevation: float
    view_index: int
    navigable_locations: tuple[Viewpoint, ...]


class Simulator:
    def __init__(self, graphs: Mapping[str, NavGraph], *, discretize_views: bool = True,
                 restrict_to_view: bool = True, camera_vfov: float = math.radians(60),
                 camera_width: int = 640, camera_height: int = 480,
                 elevation_limits: tuple[float, float] = (-math.radians(40), math.radians(40))):
        self.graphs = graphs
        self.discretize_views = discretize_views
        self.restrict_to_view = restrict_to_view
        # The simulator approximates the horizontal field of view as vfov * width / height.
        self._cos_half_hfov = math.cos(camera_vfov * camera_width / camera_height / 2)
        self.elevation_limits = elevation_limits
        self._state: SimState | None = None

    def new_episode(self, scan_id: str, viewpoint_id: str, heading: float, elevation: float) -> None:
        if scan_id not in self.graphs:
            raise KeyError(f"unknown scan {scan_id!r}")
        graph = self.graphs[scan_id]
        node = graph.node(viewpoint_id)
        self._set(graph, node, step=0, heading=heading, elevation=elevation)

    def make_action(self, index: int, heading: float = 0.0, elevation: float = 0.0) -> None:
        """Move to ``navigable_locations[index]`` (0 stays), then turn by ``heading`` / ``elevation``."""
        state = self.get_state()
        if not 0 <= index < len(state.navigable_locations):
            raise IndexError(f"invalid action index {index}: {len(state.navigable_locations)} navigable locations")
        if self.discretize_views:
            heading = math.copysign(TWO_PI / HEADING_COUNT, heading) if heading else 0.0
            elevation = math.copysign(VIEW_ANGLE, elevation) if elevation else 0.0
        target = state.navigable_locations[index]
        self._set(self.graphs[state.scan_id], target.ix, state.step + 1,
                  state.heading + heading, state.elevation + elevation)

    def get_state(self) -> SimState:
        if self._state is None:
            raise RuntimeError("call new_episode() first")
        return self._state

    def _set(self, graph: NavGraph, node: int, step: int, heading: float, elevation: float) -> None:
        heading = normalize_heading(heading)
        if self.discretize_views:
            view = view_index(heading, elevation)
            heading = (view % HEADING_COUNT) * VIEW_ANGLE
            elevation = (view // HEADING_COUNT - 1) * VIEW_ANGLE
        else:
            elevation = min(max(elevation, self.elevation_limits[0]), self.elevation_limits[1])
            view = view_index(heading, elevation)
        here = Viewpoint(graph.ids[node], node, graph.points[node], 0.0, 0.0, 0.0, view)
        nav = [here] + [
            Viewpoint(graph.ids[hop.target], hop.target, graph.points[hop.target],
                      wrap_angle(hop.heading - heading), hop.elevation - elevation, hop.distance, hop.view)
            for hop in graph.hops[node]
            if not self.restrict_to_view or math.cos(hop.heading - heading) >= self._cos_half_hfov
        ]
        nav[1:] = sorted(nav[1:], key=lambda v: math.hypot(v.rel_heading, v.rel_elevation))
        self._state = SimState(graph.scan, step, here, heading, elevation, view, tuple(nav))
