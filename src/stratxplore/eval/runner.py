"""Run an agent over episodes in batches and collect leaderboard trajectories."""

from collections.abc import Mapping, Sequence

from tqdm import tqdm

from ..agents.base import Agent
from ..data.r2r import Episode
from ..env.batch import BatchEnv
from ..env.graph import NavGraph


def run_agent(agent: Agent, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], *, batch_size: int = 64,
              max_steps: int = 30, progress: bool = True) -> list[dict]:
    """Trajectories in the leaderboard format, one per episode, in episode order.

    An episode still running after ``max_steps`` actions is stopped where it is.
    """
    env = BatchEnv(graphs)
    out: list[dict] = []
    with tqdm(total=len(episodes), desc=f"{agent.name}", unit="ep", disable=not progress, leave=False) as bar:
        for start in range(0, len(episodes), batch_size):
            obs = env.reset(episodes[start:start + batch_size])
            agent.reset(obs)
            for _ in range(max_steps):
                if env.done:
                    break
                obs = env.step(agent.act(obs))
            out.extend(env.trajectories())
            bar.update(len(obs))
    return out
