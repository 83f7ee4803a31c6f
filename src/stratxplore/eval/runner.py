"""Run an agent over episodes in batches and collect leaderboard trajectories."""

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace

from tqdm import tqdm

from ..agents.base import Agent, FreeActions, Logged, resume_episodes, save_episode
from ..data.r2r import Episode
from ..env.batch import BatchEnv, Observation
from ..env.graph import NavGraph

Intervention = Callable[[BatchEnv, list[Observation]], list[Observation]]


@dataclass(frozen=True)
class SavedEpisode:
    """An episode stopped before some decision (``snapshot``), to go on from there with ``resume_agent``."""

    instr_id: str
    env: object  # ``BatchEnv.save``
    agent: dict  # ``agents.base.save_episode``


def snapshot(env: BatchEnv, agent: Agent, index: int, observation: Observation) -> SavedEpisode:
    """Episode ``index`` of ``env`` (whose observation is ``observation``) as it stands before the agent acts."""
    return SavedEpisode(observation.instr_id, env.save(index), save_episode(agent, observation.instr_id))


def run_agent(agent: Agent, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], *, batch_size: int = 64,
              max_steps: int = 30, progress: bool = True, intervene: Intervention | None = None) -> list[dict]:
    """Trajectories in the leaderboard format, one per episode, in episode order.

    ``intervene(env, observations)``, called before each decision, may change the episodes (a kidnapping
    relocates agents; ``snapshot`` forks them) and returns the observations the agent then acts on.

    An episode still running after ``max_steps`` actions is stopped where it is. Actions an agent lists in its
    ``free_actions`` (instr_id -> count; recovery's routes to frontiers, when they are not charged to the policy)
    do not count, up to ``2 * max_steps`` actions in all. An agent that logs its episodes (recovery's explorations:
    ``logs``, instr_id -> a log with ``record()``) adds each log to its trajectory as ``"recovery"``, a field that
    evaluators ignore and ``show`` draws.
    """
    def start(env, chunk):
        obs = env.reset(chunk)
        agent.reset(obs)
        return obs

    return _run(agent, episodes, start, graphs, batch_size, max_steps, progress, intervene)


def resume_agent(agent: Agent, saved: Sequence[SavedEpisode], graphs: Mapping[str, NavGraph], *,
                 batch_size: int = 64, max_steps: int = 30, progress: bool = True,
                 intervene: Intervention | None = None) -> list[dict]:
    """``run_agent`` for episodes saved mid-way: each goes on from where it was saved, with what the agent knew
    then, and its trajectory is the whole episode. The instr_ids of ``saved`` must be distinct."""
    if len({s.instr_id for s in saved}) != len(saved):
        raise ValueError("resume_agent: an episode appears twice (the agent keeps one memory per instr_id)")

    def start(env, chunk):
        obs = env.resume([s.env for s in chunk])
        resume_episodes(agent, obs, [s.agent for s in chunk])
        return obs

    return _run(agent, saved, start, graphs, batch_size, max_steps, progress, intervene)


def _run(agent, items, start, graphs, batch_size, max_steps, progress, intervene) -> list[dict]:
    env = BatchEnv(graphs)
    out: list[dict] = []
    with tqdm(total=len(items), desc=f"{agent.name}", unit="ep", disable=not progress, leave=False) as bar:
        for first in range(0, len(items), batch_size):
            obs = start(env, items[first:first + batch_size])
            while True:
                # o.step counts every action taken; only the charged ones spend the budget.
                free = agent.free_actions if isinstance(agent, FreeActions) else {}
                moving = [not o.done and o.step - free.get(o.instr_id, 0) < max_steps and o.step < 2 * max_steps
                          for o in obs]
                if not any(moving):
                    break
                if intervene is not None:
                    obs = intervene(env, obs)
                # An episode out of budget is shown as done: acting there would log what nobody does.
                asked = [o if m else replace(o, done=True) for o, m in zip(obs, moving)]
                obs = env.step([a if m else None for a, m in zip(agent.act(asked), moving)])
            out.extend(env.trajectories())
            logs = agent.logs if isinstance(agent, Logged) else None
            for t in out[first:] if logs is not None else ():  # before the next batch may reuse an instr_id
                t["recovery"] = logs[t["instr_id"]].record()
            bar.update(len(obs))
    return out
