from collections.abc import Sequence
from typing import Protocol

from ..env.batch import Observation


class Agent(Protocol):
    name: str

    def reset(self, observations: Sequence[Observation]) -> None:
        """Called with the first observations of a new batch of episodes."""

    def act(self, observations: Sequence[Observation]) -> list[str | None]:
        """One action per observation; ignored for episodes already done."""
