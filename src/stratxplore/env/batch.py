"""Many R2R/R4R episodes at once, Gymnasium-style: ``reset(episodes)``, then ``step(actions)`` until done.

An action is a viewpoint id: a navigable neighbour (one move), any other node of the scan (the agent walks
the shortest path there and every node passed is recorded, as a frontier jump by the recovery module must
be), a route (a list of viewpoint ids, each a neighbour of the one before: the agent walks exactly that, e.g.
a path through the part of the graph it knows), or ``None`` to stop. Each is one step.
A move turns the agent toward the view of its target first, as panoramic agents do,
so the recorded heading and elevation are that view's centre. ``trajectories()`` gives the leaderboard format.
``save(i)`` and ``resume(saved)`` fork an episode: it goes on later (several times, e.g. once per kidnapping)
from where it was when saved.
"""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from ..data.r2r import Episode
from .geometry import HEADING_COUNT, VIEW_ANGLE, normalize_heading, view_index, wrap_angle
from .graph import NavGraph
from .simulator import Viewpoint


@dataclass(frozen=True, slots=True)
class Observation:
    episode: Episode
    viewpoint: str
    node: int  # index of `viewpoint` in the scan's graph
    heading: float  # [0, 2pi)
    elevation: float
    view_index: int
    step: int  # actions taken so far
    candidates: tuple[Viewpoint, ...]  # every navigable neighbour, in node order, relative to the agent's pose
    done: bool

    @property
    def instr_id(self) -> str:
        return self.episode.instr_id

    @property
    def scan(self) -> str:
        return self.episode.scan


class _Agent:
    """Mutable per-episode state; the public face is the immutable Observation."""

    __slots__ = ("episode", "graph", "node", "heading", "elevation", "step", "done", "trajectory")

    def __init__(self, episode: Episode, graph: NavGraph):
        self.episode, self.graph = episode, graph
        self.node = graph.node(episode.start)
        self.heading = normalize_heading(episode.heading)
        self.elevation = 0.0
        self.step = 0
        self.done = False
        self.trajectory = [[episode.start, self.heading, self.elevation]]

    def copy(self) -> "_Agent":
        twin = object.__new__(_Agent)
        for name in self.__slots__:
            setattr(twin, name, getattr(self, name))
        twin.trajectory = [list(t) for t in self.trajectory]
        return twin


class BatchEnv:
    def __init__(self, graphs: Mapping[str, NavGraph]):
        self.graphs = graphs
        self._agents: list[_Agent] = []

    def reset(self, episodes: Sequence[Episode]) -> list[Observation]:
        self._agents = [_Agent(ep, self._graph(ep)) for ep in episodes]
        return self.observations()

    def step(self, actions: Sequence[str | Sequence[str] | None]) -> list[Observation]:
        if len(actions) != len(self._agents):
            raise ValueError(f"got {len(actions)} actions for {len(self._agents)} episodes")
        for agent, action in zip(self._agents, actions):
            if agent.done:
                continue
            if action is None:
                agent.done = True
                continue
            agent.step += 1
            self._walk(agent, action)
        return self.observations()

    def save(self, index: int) -> object:
        """Episode ``index`` as it is now (opaque), for ``resume``."""
        return self._agents[index].copy()

    def resume(self, saved: Sequence[object]) -> list[Observation]:
        """Like ``reset``, with each episode where ``save`` found it; a saved state can be resumed many times."""
        self._agents = [s.copy() for s in saved]
        return self.observations()

    def relocate(self, index: int, viewpoint: str) -> None:
        """Put agent ``index`` at ``viewpoint`` without walking (a kidnapping); recorded as a jump."""
        agent = self._agents[index]
        agent.node = agent.graph.node(viewpoint)
        agent.trajectory.append([viewpoint, agent.heading, agent.elevation])

    @property
    def done(self) -> bool:
        return all(a.done for a in self._agents)

    def observations(self) -> list[Observation]:
        return [self._observe(a) for a in self._agents]

    def trajectories(self) -> list[dict]:
        """Leaderboard format: ``{"instr_id", "trajectory": [[viewpoint, heading, elevation], ...]}``."""
        return [{"instr_id": a.episode.instr_id, "trajectory": [list(t) for t in a.trajectory]} for a in self._agents]

    def _graph(self, episode: Episode) -> NavGraph:
        if episode.scan not in self.graphs:
            raise KeyError(f"episode {episode.instr_id}: unknown scan {episode.scan!r}")
        graph = self.graphs[episode.scan]
        if episode.start not in graph:
            raise KeyError(f"episode {episode.instr_id}: start {episode.start!r} is not in scan {episode.scan}")
        return graph

    def _walk(self, agent: _Agent, target: str | Sequence[str]) -> None:
        graph = agent.graph
        if isinstance(target, str):
            goal = self._node(agent, target)
            route = graph.path_nodes(agent.node, goal)[1:]
        else:
            route = [self._node(agent, v) for v in target]
            for a, b in zip([agent.node] + route[:-1], route):
                if a != b and b not in graph.adjacent[a]:
                    raise ValueError(f"episode {agent.episode.instr_id}: route jumps from {graph.ids[a]} to "
                                     f"non-adjacent {graph.ids[b]}")
            route = [b for a, b in zip([agent.node] + route[:-1], route) if a != b]
        for nxt in route:
            hop = next(h for h in graph.hops[agent.node] if h.target == nxt)
            agent.heading = (hop.view % HEADING_COUNT) * VIEW_ANGLE
            agent.elevation = (hop.view // HEADING_COUNT - 1) * VIEW_ANGLE
            agent.node = nxt
            agent.trajectory.append([graph.ids[nxt], agent.heading, agent.elevation])

    @staticmethod
    def _node(agent: _Agent, viewpoint: str) -> int:
        node = agent.graph.index.get(viewpoint)
        if node is None:
            raise KeyError(f"episode {agent.episode.instr_id}: {viewpoint!r} is not a viewpoint of scan "
                           f"{agent.graph.scan}")
        return node

    def _observe(self, agent: _Agent) -> Observation:
        graph, node, heading, elevation = agent.graph, agent.node, agent.heading, agent.elevation
        points = graph.points
        candidates = tuple(
            Viewpoint(graph.ids[h.target], h.target, points[h.target], wrap_angle(h.heading - heading),
                      h.elevation - elevation, h.distance, h.view)
            for h in graph.hops[node]
        )
        return Observation(agent.episode, graph.ids[node], node, heading, elevation, view_index(heading, elevation),
                           agent.step, candidates, agent.done)

