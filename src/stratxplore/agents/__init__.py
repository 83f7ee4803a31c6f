"""Policies that act in ``env.BatchEnv``: ``reset(observations)`` once, then ``act(observations) -> actions``.

An action is a viewpoint id to move to (a neighbour, or any node: the env walks the shortest path) or ``None``
to stop.
"""

from .base import Agent
from .random_walk import RandomWalkAgent, RandomWalkConfig
from .shortest import ShortestPathAgent

__all__ = ["Agent", "RandomWalkAgent", "RandomWalkConfig", "ShortestPathAgent"]
