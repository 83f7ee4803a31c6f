"""Score leaderboard trajectories against a split's reference paths, with errors that name the record."""

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..data.errors import DataError
from ..data.r2r import Episode
from ..env.graph import NavGraph
from .metrics import batch_metrics, summarize


@dataclass
class Report:
    summary: dict[str, float]
    instr_ids: list[str]  # evaluated episodes, in the order of the predictions
    metrics: dict[str, np.ndarray]  # per-episode values, aligned with instr_ids
    missing: list[str] = field(default_factory=list)  # episodes of the split with no prediction

    @property
    def per_episode(self) -> dict[str, dict[str, float]]:
        return {iid: {k: float(v[e]) for k, v in self.metrics.items()} for e, iid in enumerate(self.instr_ids)}


def load_predictions(path: str | os.PathLike) -> list:
    try:
        with open(path) as f:
            records = json.load(f)
    except FileNotFoundError:
        raise DataError(str(path), None, "file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DataError(str(path), None, f"malformed JSON ({err})") from None
    return records


def evaluate(predictions: Sequence, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], *,
             where: str = "predictions", require_all: bool = False, allow_jumps: bool = False,
             spl_reference: str = "shortest") -> Report:
    """Metrics of ``predictions`` (leaderboard records) over the episodes they name.

    Consecutive repeats of a viewpoint (turns in place) are one node. Each trajectory must start at its
    episode's start and, unless ``allow_jumps``, move only between navigable neighbours. No prediction at all
    is an error (there is nothing to average). ``spl_reference``: see ``metrics``.
    """
    by_id = {ep.instr_id: ep for ep in episodes}
    if episodes and all(len(ep.path) < 2 and ep.distance is None for ep in episodes):
        raise DataError(where, None, "this split has no reference paths to evaluate against")
    if not isinstance(predictions, list):
        raise DataError(where, None, "expected a JSON list of {instr_id, trajectory} records")
    ids, dists, preds, refs, seen = [], [], [], [], set()
    ref_nodes: dict[tuple[str, tuple[str, ...]], list[int]] = {}  # the instructions of a path share it
    for i, rec in enumerate(predictions):
        instr_id, ep, nodes = _check_record(rec, i, by_id, graphs, where, allow_jumps)
        if instr_id in seen:
            raise DataError(where, f"record {i} (instr_id {instr_id})", "duplicate instr_id")
        seen.add(instr_id)
        graph = graphs[ep.scan]
        ids.append(instr_id)
        dists.append(graph.distances)
        preds.append(nodes)
        key = (ep.scan, ep.path)
        if key not in ref_nodes:
            ref_nodes[key] = [graph.node(v) for v in ep.path]
        refs.append(ref_nodes[key])
    missing = [ep.instr_id for ep in episodes if ep.instr_id not in seen]
    if not ids:
        raise DataError(where, None, "no prediction to score: the list is empty")
    if require_all and missing:
        raise DataError(where, None, f"{len(missing)} episodes have no prediction (first: {missing[0]})")
    per = batch_metrics(dists, preds, refs, spl_reference=spl_reference)
    return Report(summarize(per), ids, per, missing)


def _check_record(rec, i: int, by_id: Mapping[str, Episode], graphs: Mapping[str, NavGraph], where: str,
                  allow_jumps: bool) -> tuple[str, Episode, list[int]]:
    def fail(problem: str):
        iid = rec.get("instr_id") if isinstance(rec, dict) else None
        raise DataError(where, f"record {i}" + (f" (instr_id {iid})" if iid is not None else ""), problem)

    if not isinstance(rec, dict) or "instr_id" not in rec or "trajectory" not in rec:
        fail("must be an object with 'instr_id' and 'trajectory'")
    instr_id = str(rec["instr_id"])
    ep = by_id.get(instr_id)
    if ep is None:
        fail("unknown instr_id for this split")
    traj = rec["trajectory"]
    if not isinstance(traj, list) or not traj:
        fail("'trajectory' must be a non-empty list of [viewpoint_id, heading, elevation]")
    graph = graphs[ep.scan]
    nodes = _fast_nodes(traj, graph, allow_jumps)
    if nodes is None:
        _diagnose(traj, graph, allow_jumps, fail)
    if nodes[0] != graph.node(ep.start):
        fail(f"trajectory starts at {graph.ids[nodes[0]]}, not at the episode's start {ep.start}")
    return instr_id, ep, nodes


def _fast_nodes(traj: list, graph: NavGraph, allow_jumps: bool) -> list[int] | None:
    """The trajectory's nodes (turns in place merged), or None if any step is malformed: the hot loop of
    evaluation, kept to exact type checks; ``_diagnose`` then finds and names the problem."""
    index, adjacent, isfinite, nodes = graph.index, graph.adjacent, math.isfinite, []
    try:
        for vp, h, e in traj:
            th, te = type(h), type(e)
            if not ((th is float or th is int) and (te is float or te is int) and isfinite(h) and isfinite(e)):
                return None
            node = index[vp]
            if not nodes:
                nodes.append(node)
            elif node != nodes[-1]:
                if not allow_jumps and node not in adjacent[nodes[-1]]:
                    return None
                nodes.append(node)
    except (KeyError, TypeError, ValueError):
        return None
    return nodes

def _diagnose(traj: list, graph: NavGraph, allow_jumps: bool, fail) -> None:
    """Step through a trajectory the fast path rejected and fail on the first bad step."""
    prev = None
    for k, step in enumerate(traj):
        if not (isinstance(step, list) and len(step) == 3 and isinstance(step[0], str)
                and all(type(a) in (int, float) and math.isfinite(a) for a in step[1:])):
            fail(f"trajectory[{k}] must be [viewpoint_id, heading, elevation] with finite angles")
        node = graph.index.get(step[0])
        if node is None:
            fail(f"trajectory[{k}]: {step[0]!r} is not a viewpoint of scan {graph.scan}")
        if prev is not None and node != prev and not allow_jumps and not graph.navigable[prev, node]:
            fail(f"trajectory[{k}]: jumps from {graph.ids[prev]} to non-adjacent {step[0]}"
                 " (record every node passed, or allow jumps)")
        prev = node
    fail("trajectory rejected")  # unreachable while the two checks agree; never pass a bad record silently
