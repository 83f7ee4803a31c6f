"""The Matterport3D simulator's own Python API (``MatterSim``) on stratxplore's navigation: no C++ build, no renderer.

Names and semantics are those of the simulator's ``include/MatterSim.hpp`` and its pybind11 bindings, so code
written for it runs as it is (``PYTHONPATH=$(stratxplore mattersim-path) python their_script.py`` makes
``import MatterSim`` find this module)::

    sim = Simulator()
    sim.setNavGraphPath("connectivity")     # <scan>_connectivity.json and scans.txt (default: the bundled graphs)
    sim.setRenderingEnabled(False)          # rendering cannot be had here; initialize() says so if it is left on
    sim.setDiscretizedViewingAngles(True)
    sim.setCameraResolution(640, 480)
    sim.setCameraVFOV(math.radians(60))
    sim.initialize()
    sim.newEpisode(["17DRP5sb8fy"], ["10c252c90fa24ef3b698c6f54d984c5c"], [0.0], [0.0])
    state = sim.getState()[0]
    sim.makeAction([1], [0.0], [0.0])       # move to navigableLocations[1]

The simulator's rules, followed here: headings wrap to [0, 2 pi) by ``fmod``; continuous elevation is clamped to
the limits (default +-0.94 rad) and ``viewIndex`` is not updated; discretized mode snaps the heading to the nearest
30 degrees (``lround``) and the elevation to -30 / 0 / +30 degrees (thresholds +-15 degrees, limits disregarded),
turns one 30-degree step by the sign of each requested change, and sets ``viewIndex = 12 * level + step``;
``navigableLocations[0]`` is the agent's own location, the others are the included, unobstructed neighbours (within
the horizontal field of view ``vfov * width / height`` under restricted navigation) sorted by
``hypot(rel_heading, rel_elevation)``; a move leaves the new location's relative fields at 0. Positions are read
as 32-bit floats, as the simulator reads them; the angles are computed from them in double precision.

What differs from the C++ simulator: no images (``rgb`` and ``depth`` are the zero arrays that the simulator
holds with rendering off, and ``initialize()`` raises if rendering or depth is on); states are snapshots (the
C++ objects change in place on the next action); an invalid action index moves no agent of the batch; ``cbf``,
``Mat``, ``resetTimers`` and ``timingInfo`` report nothing of interest; the seeded random start of
``newRandomEpisode`` is per simulator, not per process.
"""

import math
import operator
from functools import cache
from pathlib import Path

import numpy as np

from ..data.connectivity import parse_connectivity
from ..data.source import DataSource
from .rng import MinstdRand0, uniform_int, uniform_real

__all__ = ["SimState", "Simulator", "ViewPoint"]

DEFAULT_NAV_GRAPH_PATH = "./connectivity"
HEADING_COUNT = 12
HEADING_INCREMENT = 2 * math.pi / HEADING_COUNT
ELEVATION_INCREMENT = math.pi / 6


class _ReadOnly:
    """Attributes are read-only, as the bindings' ``def_readonly`` makes them (and cached objects are shared)."""

    __slots__ = ()

    def __setattr__(self, name, value):
        raise AttributeError(f"{type(self).__name__}.{name} is read-only")

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={getattr(self, k)!r}" for k in self.__slots__ if k not in ("rgb", "depth"))
        return f"{type(self).__name__}({fields})"


class ViewPoint(_ReadOnly):
    """A viewpoint relative to the agent: ``viewpointId``, ``ix`` (its record in the connectivity file), ``x y z``,
    ``rel_heading`` (clockwise, [-pi, pi]), ``rel_elevation`` and ``rel_distance`` from the agent's camera."""

    __slots__ = ("viewpointId", "ix", "x", "y", "z", "rel_heading", "rel_elevation", "rel_distance")

    def __init__(self, viewpointId, ix, x, y, z, rel_heading, rel_elevation, rel_distance):
        for name, value in zip(self.__slots__, (viewpointId, ix, x, y, z, rel_heading, rel_elevation, rel_distance)):
            object.__setattr__(self, name, value)


class SimState(_ReadOnly):
    """One agent of the batch: ``scanId``, ``step`` (actions since ``newEpisode``), ``rgb``, ``depth``, ``location``,
    ``heading``, ``elevation``, ``viewIndex`` and ``navigableLocations``."""

    __slots__ = ("scanId", "step", "rgb", "depth", "location", "heading", "elevation", "viewIndex",
                 "navigableLocations")

    def __init__(self, scanId, step, rgb, depth, location, heading, elevation, viewIndex, navigableLocations):
        for name, value in zip(self.__slots__, (scanId, step, rgb, depth, location, heading, elevation, viewIndex,
                                                navigableLocations)):
            object.__setattr__(self, name, value)


class _Scan:
    """One scan's connectivity, indexed by record as the simulator indexes it, with each record's moves."""

    def __init__(self, scan: str, records: list, where: str):
        parse_connectivity(records, scan, where)  # the project's checks: a bad file is named with its record
        self.scan = scan
        self.ids = [r["image_id"] for r in records]
        self.record = {vid: i for i, vid in enumerate(self.ids)}
        self.included = [r["included"] for r in records]
        # The simulator reads the pose as 32-bit floats.
        pos = np.array([[r["pose"][3], r["pose"][7], r["pose"][11]] for r in records], dtype=np.float32)
        self.xyz = [tuple(map(float, p)) for p in pos]
        self.hops: list[tuple] = []
        for i, rec in enumerate(records):
            moves = []
            for j, free in enumerate(rec["unobstructed"]):
                if free and j != i and self.included[j]:
                    tx, ty, tz = (float(v) for v in pos[j] - pos[i])
                    moves.append((j, self.ids[j], *self.xyz[j], tx, ty, tz, math.hypot(tx, ty),
                                  math.sqrt(tx * tx + ty * ty + tz * tz)))
            self.hops.append(tuple(moves))
        # navigableLocations per (record, heading, elevation, field of view, restricted): filled in discretized
        # mode only, where a record has at most 36 poses.
        self.cache: dict[tuple, tuple[ViewPoint, ...]] = {}

    def index(self, viewpoint: str) -> int:
        ix = self.record.get(viewpoint)
        if ix is None:
            raise ValueError(f"MatterSim: Could not find viewpointId: {viewpoint}, is viewpoint id valid? "
                             f"(scan {self.scan})")
        if not self.included[ix]:
            raise ValueError(f"MatterSim: ViewpointId: {viewpoint}, is excluded from the connectivity graph. "
                             f"(scan {self.scan})")
        return ix

    def navigable(self, ix: int, heading: float, elevation: float, cos_half_hfov: float,
                  restricted: bool) -> tuple[ViewPoint, ...]:
        cx, cy = math.cos(math.pi / 2 - heading), math.sin(math.pi / 2 - heading)  # camera direction in x-y
        out = [ViewPoint(self.ids[ix], ix, *self.xyz[ix], 0.0, 0.0, 0.0)]
        for j, vid, x, y, z, tx, ty, tz, horizontal, distance in self.hops[ix]:
            dot = tx * cx + ty * cy
            # A neighbour straight above or below has no horizontal direction: the simulator's cosine is NaN.
            cos_angle = dot / horizontal if horizontal else math.nan
            if restricted and not cos_angle >= cos_half_hfov:
                continue
            out.append(ViewPoint(vid, j, x, y, z, math.atan2(tx * cy - ty * cx, dot),
                                 math.atan2(tz, horizontal) - elevation, distance))
        out[1:] = sorted(out[1:], key=lambda v: math.sqrt(v.rel_heading ** 2 + v.rel_elevation ** 2))
        return tuple(out)


class _GraphFolder:
    """Where the connectivity comes from: the folder given to ``setNavGraphPath``, or stratxplore's data."""

    def __init__(self, path: str):
        folder = Path(path).expanduser()
        if path == DEFAULT_NAV_GRAPH_PATH and not folder.is_dir():
            folder = DataSource.resolve().root / "connectivity"  # the bundled graphs, or $STRATXPLORE_DATA_ROOT
        self.folder = folder.resolve()
        self.source = DataSource(self.folder, bundled=False)  # reads each file plain or xz-compressed
        if not self.source.exists("scans.txt"):
            raise ValueError(f"MatterSim: Could not open list of scans at: {self.folder / 'scans.txt'}, "
                             "is path valid?")
        self.scans = frozenset(self.source.read_bytes("scans.txt").decode().split())

    def scan(self, scan: str) -> _Scan:
        if scan not in self.scans:
            # The C++ simulator fails here with std::out_of_range ("map::at"), which pybind11 raises as IndexError.
            raise IndexError(f"MatterSim: unknown scanId: {scan!r} (not listed in {self.folder / 'scans.txt'})")
        return _load_scan(str(self.folder), scan)


@cache
def _load_scan(folder: str, scan: str) -> _Scan:
    # Shared by every simulator of the process, as the C++ NavGraph is: DUET makes one simulator per batch entry.
    source, name = DataSource(Path(folder), bundled=False), f"{scan}_connectivity.json"
    if not source.exists(name):
        raise ValueError(f"MatterSim: Could not open navigation graph file: {Path(folder) / name}, is path valid?")
    return _Scan(scan, source.read_json(name), str(source.path(name)))


class Simulator:
    """A batch of agents in Matterport3D scans (``setBatchSize``), driven with lists, one entry per agent."""

    def __init__(self):
        self._initialized = False
        self._rendering = True
        self._depth = False
        self._discretized = False
        self._restricted = True
        self._preloading = False
        self._width, self._height = 320, 240
        self._vfov = 0.8
        self._min_elevation, self._max_elevation = -0.94, 0.94
        self._batch_size = 1
        self._cache_size = 200
        self._seed = 1
        self._nav_graph_path = DEFAULT_NAV_GRAPH_PATH
        self._dataset_path = "./data/v1/scans/"
        self._graphs: _GraphFolder | None = None
        self._random: MinstdRand0 | None = None
        self._states: list[SimState] = []

    # Configuration. As in the simulator, these setters are ignored once initialize() has run; the camera's field of
    # view and the elevation limits (below) can change at any time.
    def setDatasetPath(self, path: str) -> None:
        self._configure(dataset_path=str(path))  # kept, unused: there are no images to read

    def setNavGraphPath(self, path: str) -> None:
        self._configure(nav_graph_path=str(path))

    def setRenderingEnabled(self, value: bool) -> None:
        self._configure(rendering=bool(value))

    def setDepthEnabled(self, value: bool) -> None:
        self._configure(depth=bool(value))

    def setDiscretizedViewingAngles(self, value: bool) -> None:
        self._configure(discretized=bool(value))

    def setRestrictedNavigation(self, value: bool) -> None:
        self._configure(restricted=bool(value))

    def setPreloadingEnabled(self, value: bool) -> None:
        self._configure(preloading=bool(value))  # kept, unused: the graphs load in milliseconds

    def setBatchSize(self, size: int) -> None:
        self._configure(batch_size=_unsigned(size, "setBatchSize"))

    def setCacheSize(self, size: int) -> None:
        self._configure(cache_size=_unsigned(size, "setCacheSize"))  # kept, unused: no textures

    def setSeed(self, seed: int) -> None:
        self._configure(seed=operator.index(seed))

    def _configure(self, **settings) -> None:
        if not self._initialized:
            for name, value in settings.items():
                setattr(self, "_" + name, value)

    def setCameraResolution(self, width: int, height: int) -> None:
        width, height = operator.index(width), operator.index(height)
        if width <= 0 or height <= 0:
            raise ValueError(f"MatterSim: setCameraResolution needs a positive width and height, got {width} x "
                             f"{height}")
        self._width, self._height = width, height

    def setCameraVFOV(self, vfov: float) -> None:
        self._vfov = _finite(vfov, "setCameraVFOV vfov")
        if not 0 < self._vfov < math.pi:
            raise ValueError(f"MatterSim: setCameraVFOV needs 0 < vfov < pi radians, got {vfov!r}")

    def setElevationLimits(self, min: float, max: float) -> bool:
        """Accepted (and True returned) only for ``-pi/2 < min < 0 < max < pi/2``, as in the simulator."""
        if -math.pi / 2 < min < 0.0 < max < math.pi / 2:
            self._min_elevation, self._max_elevation = float(min), float(max)
            return True
        return False

    def initialize(self) -> None:
        if self._rendering or self._depth:
            what = "rendering" if self._rendering else "depth rendering"
            raise RuntimeError(
                f"MatterSim (stratxplore): {what} is not available: stratxplore reproduces the simulator's "
                "navigation only, without images. Call setRenderingEnabled(False) and setDepthEnabled(False) before "
                "initialize(), and read precomputed view features (HDF5, 36 views per viewpoint) instead of rgb.")
        self._graphs = _GraphFolder(self._nav_graph_path)
        self._random = MinstdRand0(self._seed)
        # The simulator allocates each agent's images once; with rendering off they stay black.
        self._images = [(np.zeros((self._height, self._width, 3), np.uint8),
                         np.zeros((self._height, self._width, 1), np.uint16)) for _ in range(self._batch_size)]
        # Until the first episode each agent's state is blank, as the simulator's are (no location, no actions).
        self._states = [SimState("", 0, rgb, depth, None, 0.0, 0.0, 0, []) for rgb, depth in self._images]
        self._initialized = True

    # Episodes and actions.
    def newEpisode(self, scanIds, viewpointIds, headings, elevations) -> None:
        if not self._initialized:
            self.initialize()  # as the simulator does
        places = []
        for i in range(self._batch_size):
            scan = self._graphs.scan(_at(scanIds, i, "scanIds"))
            places.append((scan, scan.index(_at(viewpointIds, i, "viewpointIds"))))
        poses = [self._pose(_finite(_at(headings, i, "headings"), f"headings[{i}]"),
                            _finite(_at(elevations, i, "elevations"), f"elevations[{i}]"))
                 for i in range(self._batch_size)]
        self._states = [self._state(scan, ix, 0, *pose, i) for i, ((scan, ix), pose) in enumerate(zip(places, poses))]

    def newRandomEpisode(self, scanIds) -> None:
        """A random included viewpoint of each scan, by the seeded generator; headings as the simulator draws them
        (a fresh default-seeded generator per call, so the same on every call); elevation 0."""
        if not self._initialized:
            self.initialize()
        heading_random = MinstdRand0()
        viewpoints, headings = [], []
        for scan_id in scanIds:
            scan = self._graphs.scan(scan_id)
            ix = start = uniform_int(self._random, 0, len(scan.ids) - 1)
            while not scan.included[ix]:
                ix = (ix + 1) % len(scan.ids)
                if ix == start:
                    raise RuntimeError(f"MatterSim: ScanId: {scan_id} has no included viewpoints!")
            viewpoints.append(scan.ids[ix])
            headings.append(uniform_real(heading_random, 0.0, 2 * math.pi))
        self.newEpisode(scanIds, viewpoints, headings, [0.0] * len(scanIds))

    def getState(self) -> list[SimState]:
        """The batch's states: an empty list before ``initialize()``, blank states (``location`` None) until the
        first ``newEpisode``, as in the simulator. Copies, as the simulator's binding hands out: changing one
        (reversing its ``navigableLocations``, say) changes nothing in the simulator."""
        return [SimState(s.scanId, s.step, s.rgb, s.depth, s.location, s.heading, s.elevation, s.viewIndex,
                         list(s.navigableLocations)) for s in self._states]

    def makeAction(self, index, heading, elevation) -> None:
        """Per agent: move to ``navigableLocations[index]`` (0 stays), then turn by ``heading`` and ``elevation``
        (radians; in discretized mode one 30-degree step by each sign)."""
        if not self._initialized:
            raise RuntimeError("MatterSim: newEpisode must be called before makeAction")
        moves = []
        for i in range(self._batch_size):
            k = _unsigned(_at(index, i, "index"), "makeAction index")
            state = self._states[i]
            if k >= len(state.navigableLocations):
                raise ValueError(f"MatterSim: Invalid action index: {k} in environment {i} of {self._batch_size}"
                                 + ("" if state.location else " (call newEpisode first)"))
            moves.append((state, state.navigableLocations[k].ix,
                          _turn(_finite(_at(heading, i, "heading"), f"heading[{i}]"), HEADING_INCREMENT,
                                self._discretized),
                          _turn(_finite(_at(elevation, i, "elevation"), f"elevation[{i}]"), ELEVATION_INCREMENT,
                                self._discretized)))
        states = []
        for i, (state, ix, dh, de) in enumerate(moves):
            heading, elevation, view = self._pose(state.heading + dh, state.elevation + de)
            scan = self._graphs.scan(state.scanId)
            states.append(self._state(scan, ix, state.step + 1, heading, elevation, view, i))
        self._states = states

    def close(self) -> None:
        self._initialized = False

    def resetTimers(self) -> None:
        pass  # nothing is rendered, so there is nothing to time

    def timingInfo(self) -> str:
        return "MatterSim (stratxplore): no rendering, no timers"

    def _pose(self, heading: float, elevation: float) -> tuple[float, float, int]:
        """The simulator's ``setHeadingElevation``: (heading, elevation, viewIndex); outside discretized mode the
        simulator never sets ``viewIndex``, which stays 0."""
        heading = math.fmod(heading, 2 * math.pi)
        while heading < 0.0:
            heading += 2 * math.pi
        if not self._discretized:
            return heading, max(min(elevation, self._max_elevation), self._min_elevation), 0
        step = math.floor(heading / HEADING_INCREMENT + 0.5)  # lround of a non-negative value
        step = 0 if step == HEADING_COUNT else step
        level = 0 if elevation < -ELEVATION_INCREMENT / 2 else 2 if elevation > ELEVATION_INCREMENT / 2 else 1
        return step * HEADING_INCREMENT, (level - 1) * ELEVATION_INCREMENT, step + HEADING_COUNT * level

    def _state(self, scan: _Scan, ix: int, step: int, heading: float, elevation: float, view: int,
               slot: int) -> SimState:
        cos_half_hfov = math.cos(self._vfov * self._width / self._height / 2.0)
        key = (ix, heading, elevation, cos_half_hfov, self._restricted)
        nav = scan.cache.get(key)
        if nav is None:
            nav = scan.navigable(ix, heading, elevation, cos_half_hfov, self._restricted)
            if self._discretized:
                scan.cache[key] = nav
        rgb, depth = self._images[slot]
        return SimState(scan.scan, step, rgb, depth, nav[0], heading, elevation, view, list(nav))


def _at(values, i: int, name: str):
    try:
        return values[i]
    except IndexError:
        # The simulator reads each list with std::vector::at, which pybind11 raises as IndexError.
        raise IndexError(f"MatterSim: {name} has {len(values)} entries, the batch size needs entry {i}") from None


def _finite(value, what: str) -> float:
    """An angle as a float; NaN or an infinity would put the agent nowhere (every later heading NaN)."""
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"MatterSim: {what} must be a finite number of radians, got {value!r}")
    return value


def _unsigned(value, what: str) -> int:
    if isinstance(value, float) or value < 0:
        raise TypeError(f"MatterSim: {what} must be a non-negative integer, got {value!r}")
    return operator.index(value)


def _turn(change: float, increment: float, discretized: bool) -> float:
    if not discretized:
        return change
    return increment if change > 0.0 else -increment if change < 0.0 else change


def shim_path() -> Path:
    """The folder whose ``MatterSim.py`` re-exports this module; put it on ``PYTHONPATH`` to run unchanged code."""
    return Path(__file__).resolve().parent / "shim"
