"""Navigation graphs, the simulator's geometry, and batched episodes. No torch here."""

from .batch import BatchEnv, Observation
from .graph import GraphStore, NavGraph
from .simulator import SimState, Simulator, Viewpoint

__all__ = ["BatchEnv", "GraphStore", "NavGraph", "Observation", "SimState", "Simulator", "Viewpoint"]
