"""Metric tables: run agents on a split, evaluate, and format the results as Markdown."""

from collections.abc import Mapping, Sequence

from ..agents.base import Agent
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..eval.evaluate import evaluate
from ..eval.runner import run_agent

COLUMNS = (("tl", "TL"), ("ne", "NE"), ("sr", "SR"), ("osr", "OSR"), ("spl", "SPL"),
           ("ndtw", "nDTW"), ("sdtw", "SDTW"), ("cls", "CLS"))
# The columns of the paper's tables: Table I (R2R) and Table II (R4R).
TASK_COLUMNS = {"r2r": ("tl", "ne", "sr", "osr", "spl", "ndtw"), "r4r": ("ne", "tl", "sr", "cls", "ndtw", "sdtw")}


def compare_agents(agents: Sequence[Agent], episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                   max_steps: int = 30, progress: bool = True) -> dict[str, dict[str, float]]:
    """``{agent name: metrics summary}`` on the same episodes."""
    rows = {}
    for agent in agents:
        trajectories = run_agent(agent, episodes, graphs, max_steps=max_steps, progress=progress)
        rows[agent.name] = evaluate(trajectories, episodes, graphs, where=f"{agent.name} trajectories").summary
    return rows


def markdown_table(rows: Mapping[str, Mapping[str, float]], title: str = "",
                   columns: Sequence[str] | None = None) -> str:
    """One row per agent; ``columns`` (metric keys) default to every metric."""
    labels = dict(COLUMNS)
    keys = list(columns) if columns is not None else list(labels)
    head = "| agent | " + " | ".join(labels[k] for k in keys) + " | episodes |"
    rule = "|---|" + "---:|" * (len(keys) + 1)
    body = ["| " + name + " | " + " | ".join(f"{m[k]:.2f}" for k in keys) + f" | {m['episodes']} |"
            for name, m in rows.items()]
    return "\n".join(([f"**{title}**", ""] if title else []) + [head, rule] + body)


def task_markdown(dataset: str, results: Mapping[str, Mapping[str, Mapping[str, float]]], sampled: Mapping[str, int],
                  max_steps: int, paper: Mapping[str, Mapping[str, Mapping[str, float]]] | None = None) -> str:
    """The paper's Table I (R2R) or II (R4R) layout: one table per split, our agents, then the paper's rows where
    they are known (``paper``: ``{row name: {split: {metric: value}}}``)."""
    columns = TASK_COLUMNS[dataset]
    out = []
    for split, rows in results.items():
        n = next(iter(rows.values()))["episodes"] if rows else 0
        scope = (f"a fixed random sample of {n} of its {sampled[split]} episodes" if n < sampled[split]
                 else f"all {n} episodes")
        out += [markdown_table(rows, f"{dataset.upper()} {split}: {scope}, at most {max_steps} actions", columns)]
        for name, by_split in (paper or {}).items():
            known = by_split.get(split)
            if known:
                out[-1] += ("\n| " + name + " | " + " | ".join(f"{known[k]}" if k in known else "" for k in columns)
                            + " | |")
        out.append("")
    if paper:
        out.append("Rows marked (paper) are the paper's figures (CLIP image features, its own planner; blank where "
                   "experiments/paper.py does not hold the figure), not measured here.")
    out.append("`shortest` follows the start-goal geodesic (an upper bound, not an agent); TL and NE in metres, the "
               "rest in percent.")
    return "\n".join(out)


def stop_cell(threshold: float | None) -> str:
    """A table's cell for the stop rule (``RecoveryConfig.stop_threshold``)."""
    return "off" if threshold is None else f"{threshold:g}"
