"""One episode on its scan's top-down graph (matplotlib, PNG): every floor it touches, the reference path, the
agent's path in order, the switch's explorations and the frontiers it weighed, a kidnap jump, start and goal, and
the instruction and metrics as the caption."""

import math
import os
import textwrap
from collections.abc import Mapping

import numpy as np

from ..data.errors import DataError
from ..data.r2r import Episode
from ..env.graph import NavGraph
from ..eval.evaluate import evaluate
from .kidnap import jump_leg

PANEL_INCHES, DPI = 8.0, 100  # each floor's panel is 800 pixels wide


def figure_size(xy: np.ndarray, level: np.ndarray, shown: list[int]) -> tuple[float, float]:
    """(width, height) in inches: one panel per floor, as tall as the widest floor's plan needs (plus the
    caption), between 4 and 12 inches."""
    ratio = max(np.ptp(xy[level == f, 1]) / max(np.ptp(xy[level == f, 0]), 1.0) for f in shown)
    return PANEL_INCHES * len(shown), float(np.clip(PANEL_INCHES * ratio + 1.6, 4.0, 12.0))


def floors(graph: NavGraph, gap: float = 1.0) -> np.ndarray:
    """(N,) floor number of each node: floor heights (camera z minus camera height) split where they jump by more
    than ``gap`` metres."""
    level = graph.positions[:, 2] - graph.heights
    order = np.argsort(level)
    out = np.zeros(len(level), int)
    out[order] = np.concatenate([[0], np.cumsum(np.diff(level[order]) > gap)])
    return out


def check_annotations(record: Mapping, graph: NavGraph, where: str) -> None:
    """The ``recovery`` and ``kidnap`` fields of a record (as ``run`` and ``study kidnap`` write them), checked
    before anything is drawn: a DataError naming the file, the record and the field."""
    at = f"instr_id {record.get('instr_id')}"

    def fail(field, problem):
        raise DataError(where, at, f"{field}: {problem}")

    def viewpoint(field, value):
        if not isinstance(value, str) or value not in graph:
            fail(field, f"{value!r} is not a viewpoint of scan {graph.scan}")

    _check_recovery(record.get("recovery", []), fail, viewpoint)
    kidnap = record.get("kidnap")
    if kidnap is not None:
        if not isinstance(kidnap, Mapping):
            fail("kidnap", "must be an object with 'from', 'to', 'step' and 'scenario'")
        viewpoint("kidnap.from", kidnap.get("from"))
        viewpoint("kidnap.to", kidnap.get("to"))
        step = kidnap.get("step")
        if isinstance(step, bool) or not isinstance(step, int) or step < 0:
            fail("kidnap.step", f"must be a whole number >= 0, got {step!r}")
        if not isinstance(kidnap.get("scenario"), str):
            fail("kidnap.scenario", f"must be a scenario's name, got {kidnap.get('scenario')!r}")


def _check_recovery(explorations, fail, viewpoint) -> None:
    if not isinstance(explorations, list):
        fail("recovery", "must be a list of explorations")
    for i, e in enumerate(explorations):
        if not isinstance(e, Mapping) or not isinstance(e.get("frontiers"), list):
            fail(f"recovery[{i}]", "must be an object with 'target' and a list of 'frontiers'")
        viewpoint(f"recovery[{i}].target", e.get("target"))
        for j, f in enumerate(e["frontiers"]):
            name = f"recovery[{i}].frontiers[{j}]"
            if not isinstance(f, Mapping):
                fail(name, "must be an object with 'node' and 'score'")
            viewpoint(f"{name}.node", f.get("node"))
            score = f.get("score")
            if isinstance(score, bool) or not isinstance(score, int | float) or not math.isfinite(score):
                fail(f"{name}.score", f"must be a finite number, got {score!r}")


def draw_episode(episode: Episode, record: Mapping, graphs: Mapping[str, NavGraph], out: str | os.PathLike,
                 where: str = "predictions") -> dict:
    """Write the picture of ``record`` (a leaderboard record, with ``recovery`` and ``kidnap`` when present, from
    the file ``where``) to ``out``; returns the episode's metrics."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..data.io import atomic_write

    graph = graphs[episode.scan]
    metrics = evaluate([dict(record)], [episode], graphs, where=where, allow_jumps=True).per_episode[episode.instr_id]
    check_annotations(record, graph, where)
    walked = [graph.node(v) for v, *_ in record["trajectory"]]
    reference = [graph.node(v) for v in episode.path]
    level = floors(graph)
    shown = sorted({int(level[n]) for n in walked + reference})
    xy = graph.positions[:, :2]
    fig, axes = plt.subplots(1, len(shown), figsize=figure_size(xy, level, shown), dpi=DPI, squeeze=False)
    frontiers = {f["node"]: f["score"] for e in record.get("recovery", []) for f in e["frontiers"]}
    targets = {e["target"] for e in record.get("recovery", [])}
    kidnap = record.get("kidnap")
    leap = (graph.node(kidnap["from"]), graph.node(kidnap["to"])) if kidnap else None
    jump = jump_leg(walked, graph, kidnap) if kidnap else None  # drawn as an arrow, not as a leg the agent walked
    for ax, floor in zip(axes[0], shown):
        _draw_floor(ax, plt, graph, level == floor, xy, walked, reference, jump, frontiers, targets, leap)
        ax.set_title(f"{episode.scan}, floor {floor}", fontsize=9)
    handles, labels = axes[0][0].get_legend_handles_labels()
    if frontiers:
        handles.append(plt.Line2D([], [], marker="o", ls="", mfc="none", mec="tab:orange"))
        labels.append("frontiers weighed (S; square: chosen)")
    if leap:
        handles.append(plt.Line2D([], [], color="tab:red", ls="--", lw=2))
        labels.append("kidnap jump")
    axes[0][0].legend(handles, labels, fontsize=7, loc="best")
    caption = (f"{episode.instr_id}: " + textwrap.fill(episode.instruction, 140) + "\n"
               + f"SR {metrics['sr']:.0f}  SPL {metrics['spl']:.2f}  NE {metrics['ne']:.2f} m  TL {metrics['tl']:.2f} m"
               + f"  nDTW {metrics['ndtw']:.2f}  explorations {len(record.get('recovery', []))}"
               + (f"  kidnapped at step {record['kidnap']['step']} ({record['kidnap']['scenario']})"
                  if record.get("kidnap") else ""))
    fig.text(0.01, 0.01, caption, fontsize=7, va="bottom", ha="left", wrap=True)
    fig.subplots_adjust(left=0.05, right=0.98, top=0.95, bottom=0.14)
    atomic_write(out, lambda f: fig.savefig(f, format="png", dpi=DPI), binary=True)
    plt.close(fig)
    return metrics



def _draw_floor(ax, plt, graph: NavGraph, on: np.ndarray, xy: np.ndarray, walked, reference, jump, frontiers,
                targets, leap) -> None:
    """One floor's panel: the graph, the reference and the agent's path, the frontiers weighed, the kidnap."""
    rows, cols = np.nonzero(graph.navigable & on[:, None] & on[None, :])
    for a, b in zip(rows, cols):
        if a < b:
            ax.plot(*xy[[a, b]].T, color="0.85", lw=0.8, zorder=1)
    ax.scatter(*xy[on].T, s=8, color="0.6", zorder=2)
    _path(ax, xy, [n for n in reference if on[n]], "tab:green", 6, "reference", 3)
    _path(ax, xy, walked, "tab:blue", 2.2, "agent", 4, on, jump)
    for k, n in enumerate(walked):
        if on[n]:
            ax.annotate(str(k), xy[n], fontsize=6, color="tab:blue", xytext=(3, 3), textcoords="offset points")
    for vid, score in frontiers.items():
        n = graph.node(vid)
        if on[n]:
            ax.scatter(*xy[n], s=60, facecolor="none", edgecolor="tab:orange", lw=1.5, zorder=5,
                       marker="s" if vid in targets else "o")
            ax.annotate(f"{score:.2f}", xy[n], fontsize=6, color="tab:orange", xytext=(4, -8),
                        textcoords="offset points")
    if leap:
        a, b = leap
        ax.annotate("", xy[b], xy[a], arrowprops=dict(arrowstyle="->", color="tab:red", lw=2, ls="--"), zorder=6)
    start, goal = reference[0], reference[-1]
    if on[start]:
        ax.scatter(*xy[start], s=120, marker="^", color="tab:green", edgecolor="k", zorder=7, label="start")
    if on[goal]:
        ax.scatter(*xy[goal], s=220, marker="*", color="gold", edgecolor="k", zorder=7, label="goal")
        ax.add_patch(plt.Circle(xy[goal], 3.0, color="gold", alpha=0.12, zorder=0))
    ax.set_aspect("equal")
    ax.tick_params(labelsize=7)


def _path(ax, xy, nodes, color, width, label, z, keep=None, gap_after=None):
    if not nodes:
        return
    pts = xy[nodes]
    if keep is not None:  # only the legs on this floor
        mask = keep[nodes]
        pts = np.where(mask[:, None], pts, np.nan)
    if gap_after is not None:  # no leg from node gap_after to the next
        pts = np.insert(pts, gap_after + 1, np.nan, axis=0)
    ax.plot(*pts.T, color=color, lw=width, alpha=0.6 if label == "reference" else 0.9, label=label, zorder=z,
            solid_capstyle="round")
