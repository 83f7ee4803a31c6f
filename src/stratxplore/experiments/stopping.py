"""Where an agent stops, by the length of the reference path: does it stop short of the goal, walk past it, or
stop at it? It says at which lengths an agent that walks too far (results/stopping_r4r/) goes wrong, and how.

Each episode that fails is put in one class by where it ended: *passed the goal* (it came within 3 m of the goal
and stopped elsewhere), *short* (never near the goal, and its end lies nearest a reference node before the last
quarter of the path), or *astray* (the rest: it ended nearest the path's last quarter without reaching the goal,
or nowhere near the path). ``progress`` is how far along the reference its end lies, the reference length up to
the reference node nearest to the end over the whole length.
"""

from collections.abc import Mapping, Sequence

import numpy as np

from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..eval.metrics import SUCCESS_DISTANCE

BINS = (0.0, 10.0, 15.0, 20.0, 30.0, 40.0, float("inf"))  # reference length, metres
SHORT_BEFORE = 0.75  # an end nearest a reference node before this share of the path is "short"


def stop_record(graph: NavGraph, episode: Episode, trajectory: Sequence[str]) -> dict:
    """One episode's stop: reference and walked length, where along the reference it ended, and its class."""
    ref = [graph.node(v) for v in episode.path]
    walk = [graph.node(v) for v in trajectory]
    walk = [v for i, v in enumerate(walk) if i == 0 or v != walk[i - 1]]
    d = graph.distances
    along = np.concatenate([[0.0], np.cumsum([d[a, b] for a, b in zip(ref[:-1], ref[1:])])])
    length = float(along[-1])
    end, goal = walk[-1], ref[-1]
    nearest = int(np.argmin(d[end, ref]))
    progress = float(along[nearest] / length) if length > 0 else 1.0
    success = d[end, goal] < SUCCESS_DISTANCE
    near_goal = min(d[v, goal] for v in walk) < SUCCESS_DISTANCE
    kind = ("success" if success else "passed the goal" if near_goal
            else "short" if progress < SHORT_BEFORE else "astray")
    return {"length": length, "walked": float(sum(d[a, b] for a, b in zip(walk[:-1], walk[1:]))),
            "progress": progress, "kind": kind, "moves": len(walk) - 1, "reference_moves": len(ref) - 1}


def stopping_table(records: Sequence[dict], bins: Sequence[float] = BINS) -> list[dict]:
    """Per reference-length bin (and all): episodes, SR, walked / reference length, each failure class's share,
    the mean progress at the end, moves against the reference's."""
    rows = []
    edges = list(zip(bins[:-1], bins[1:])) + [(bins[0], bins[-1])]
    for low, high in edges:
        part = [r for r in records if low <= r["length"] < high]
        if not part:
            continue
        share = {k: round(100 * sum(r["kind"] == k for r in part) / len(part), 2)
                 for k in ("success", "short", "passed the goal", "astray")}
        rows.append({"bin": "all" if (low, high) == (bins[0], bins[-1]) else _label(low, high),
                     "episodes": len(part), **share,
                     "walked_over_reference": round(float(np.mean([r["walked"] / max(r["length"], 0.01)
                                                                   for r in part])), 3),
                     "progress": round(float(np.mean([r["progress"] for r in part])), 3),
                     "moves": round(float(np.mean([r["moves"] for r in part])), 2),
                     "reference_moves": round(float(np.mean([r["reference_moves"] for r in part])), 2)})
    return rows


def _label(low: float, high: float) -> str:
    return f"{low:g} m and more" if high == float("inf") else f"{low:g} to {high:g} m"


def stop_records(graphs: Mapping[str, NavGraph], episodes: Sequence[Episode], trajectories: Sequence[dict]
                 ) -> list[dict]:
    """``stop_record`` of each episode, its trajectory in the leaderboard format (the same order)."""
    return [stop_record(graphs[ep.scan], ep, [step[0] for step in t["trajectory"]])
            for ep, t in zip(episodes, trajectories)]


def stopping_markdown(result: Mapping) -> str:
    lines = [f"Where the {result['agent']} agent stops on {result['dataset'].upper()} {result['split']} "
             f"({result['episodes']} episodes, {result['max_steps']} moves at most), by reference length. A failure "
             "has *passed the goal* (came within 3 m of it), stopped *short* (its end nearest the reference before "
             f"its last quarter) or gone *astray*; progress: how far along the reference its end lies.", "",
             "| reference length | episodes | SR | short | passed the goal | astray | walked / reference | progress "
             "| moves | reference moves |", "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['bin']} | {r['episodes']} | {r['success']} | {r['short']} | {r['passed the goal']} | "
              f"{r['astray']} | {r['walked_over_reference']} | {r['progress']} | {r['moves']} | "
              f"{r['reference_moves']} |" for r in result["table"]]
    return "\n".join(lines)
