"""Metric tables: run agents on a split, evaluate, and format the results as Markdown."""

from collections.abc import Mapping, Sequence

from ..agents.base import Agent
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..eval.evaluate import evaluate
from ..eval.runner import run_agent

COLUMNS = (("tl", "TL"), ("ne", "NE"), ("sr", "SR"), ("osr", "OSR"), ("spl", "SPL"),
           ("ndtw", "nDTW"), ("sdtw", "SDTW"), ("cls", "CLS"))


def compare_agents(agents: Sequence[Agent], episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                   max_steps: int = 30, progress: bool = True) -> dict[str, dict[str, float]]:
    """``{agent name: metrics summary}`` on the same episodes."""
    rows = {}
    for agent in agents:
        trajectories = run_agent(agent, episodes, graphs, max_steps=max_steps, progress=progress)
        rows[agent.name] = evaluate(trajectories, episodes, graphs, where=f"{agent.name} trajectories").summary
    return rows


def markdown_table(rows: Mapping[str, Mapping[str, float]], title: str = "") -> str:
    head = "| agent | " + " | ".join(label for _, label in COLUMNS) + " | episodes |"
    rule = "|---|" + "---:|" * (len(COLUMNS) + 1)
    body = ["| " + name + " | " + " | ".join(f"{m[key]:.2f}" for key, _ in COLUMNS) + f" | {m['episodes']} |"
            for name, m in rows.items()]
    return "\n".join(([f"**{title}**", ""] if title else []) + [head, rule] + body)
