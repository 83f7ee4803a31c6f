"""The agent interface, what the runner and the kidnap replay may read from an agent beyond it, and forking an
agent's episodes mid-way.

Every agent has ``name``, ``reset`` and ``act`` (``Agent``). The rest is declared, each a protocol an agent meets or
not (checked with ``isinstance``, never read with a ``getattr`` default):

- ``Resumable``: it keeps what it knows about each episode in dicts keyed by instr_id and names them in
  ``episode_fields``; then ``save_episode`` and ``resume_episodes`` can copy an episode's memory out at some step
  and start it again from there, as many times as needed. The kidnapping study does that: the steps before a kidnap
  are the same in all its runs, so they are taken once. ``Wrapper``: it acts through a ``policy``, saved with it.
- ``FreeActions``: some of its moves are not charged to the move budget (recovery's routes to frontiers).
- ``Logged``: it logs each episode (recovery's explorations), which the runner adds to the trajectory.
"""

import copy
from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

from ..env.batch import Observation


class Agent(Protocol):
    name: str

    def reset(self, observations: Sequence[Observation]) -> None:
        """Called with the first observations of a new batch of episodes."""

    def act(self, observations: Sequence[Observation]) -> list[str | None]:
        """One action per observation; ignored for episodes already done."""


@runtime_checkable
class Resumable(Protocol):
    episode_fields: tuple[str, ...]  # attributes, each a dict instr_id -> what the agent knows of that episode


@runtime_checkable
class Wrapper(Protocol):
    policy: object  # the policy it acts through, itself an agent's policy (saved and resumed with it)


@runtime_checkable
class FreeActions(Protocol):
    free_actions: Mapping[str, int]  # instr_id -> actions taken so far that the move budget does not count


@runtime_checkable
class Logged(Protocol):
    logs: Mapping  # instr_id -> a log with ``record() -> list[dict]``, added to the trajectory as "recovery"


def save_episode(agent, instr_id: str) -> dict:
    """A deep copy of everything ``agent`` (and the policy it wraps) keeps about episode ``instr_id``."""
    if not isinstance(agent, Resumable):
        raise TypeError(f"agent {agent.name!r} does not say what it keeps per episode (episode_fields): its "
                        "episodes cannot be saved and resumed")
    state = {name: copy.deepcopy(getattr(agent, name)[instr_id]) for name in agent.episode_fields}
    if isinstance(agent, Wrapper):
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
    if isinstance(agent, Wrapper):
        _restore(agent.policy, observations, [state["policy"] for state in saved])
