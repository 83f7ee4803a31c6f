from collections.abc import Mapping, Sequence

from ..env.batch import Observation
from ..env.graph import NavGraph


class ShortestPathAgent:
    """The oracle: takes the next node on the shortest path to the episode's goal, and stops there."""

    name = "shortest"

    def __init__(self, graphs: Mapping[str, NavGraph]):
        self.graphs = graphs

    def reset(self, observations: Sequence[Observation]) -> None:
        hidden = next((o.episode.instr_id for o in observations if o.episode.distance is None), None)
        if hidden is not None:
            raise ValueError(f"the shortest-path oracle needs each episode's goal, and {hidden} has none (the test "
                             "split hides its goals)")

    def act(self, observations: Sequence[Observation]) -> list[str | None]:
        actions = []
        for o in observations:
            graph = self.graphs[o.scan]
            goal = graph.node(o.episode.goal)
            actions.append(None if o.done or o.node == goal else graph.ids[graph.path_nodes(o.node, goal)[1]])
        return actions
