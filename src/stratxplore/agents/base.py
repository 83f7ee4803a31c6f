"""The agent interface, and forking an agent's episodes mid-way.

An agent that keeps what it knows about each episode in dicts keyed by instr_id names them in ``episode_fields``
(and, when it wraps a policy, keeps it as ``.policy``); then ``save_episode`` and ``resume_episodes`` can copy an
episode's memory out at some step and start it again from there, as many times as needed. The kidnapping study does
that: the steps before a kidnap are the same in all its runs, so they are taken once.
"""

import copy
from collections.abc import Sequence
from typing import Protocol

from ..env.batch import Observation


class Agent(Protocol):
    name: str

    def reset(self, observations: Sequence[Observation]) -> None:
        """Called with the first observations of a new batch of episodes."""

    def act(self, observations: Sequence[Observation]) -> list[str | None]:
        """One action per observation; ignored for episodes already done."""


def save_episode(agent, instr_id: str) -> dict:
    """A deep copy of everything ``agent`` (and the policy it wraps) keeps about episode ``instr_id``."""
    if not hasattr(agent, "episode_fields"):
        raise TypeError(f"agent {agent.name!r} does not say what it keeps per episode (episode_fields): its "
                        "episodes cannot be saved and resumed")
    state = {name: copy.deepcopy(getattr(agent, name)[instr_id]) for name in agent.episode_fields}
    if hasattr(agent, "policy"):
        state["policy"] = save_episode(agent.policy, instr_id)
    return state


def resume_episodes(agent, observations: Sequence[Observation], saved: Sequence[dict]) -> None:
    """``agent.reset(observations)``, then each episode's memory as ``save_episode`` copied it (copied again: one
    saved state may be resumed many times)."""
    agent.reset(observations)
    _restore(agent, observations, saved)


def _restore(agent, observations: Sequence[Observation], saved: Sequence[dict]) -> None:
    for o, state in zip(observations, saved):
        for name in agent.episode_fields:
            getattr(agent, name)[o.instr_id] = copy.deepcopy(state[name])
    if hasattr(agent, "policy"):
        _restore(agent.policy, observations, [state["policy"] for state in saved])
