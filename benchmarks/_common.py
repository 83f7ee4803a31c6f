"""Shared helpers for the benchmarks: one-core pinning, timing, straightforward networkx graphs."""

import json
import os
import time

import networkx as nx
import numpy as np


def pin_one_core() -> None:
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})


def best_of(fn, repeat: int = 3):
    """(best seconds, last result) over ``repeat`` runs."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def nx_graph(source, scan: str) -> nx.Graph:
    """The scan's graph the way the R2R evaluation scripts build it: networkx, Euclidean edge weights."""
    records = json.loads(source.read_bytes(f"connectivity/{scan}_connectivity.json"))
    graph = nx.Graph()
    for rec in records:
        if not rec["included"]:
            continue
        p = np.array([rec["pose"][3], rec["pose"][7], rec["pose"][11]])
        graph.add_node(rec["image_id"], position=p)
        for j, ok in enumerate(rec["unobstructed"]):
            if ok and records[j]["included"]:
                q = np.array([records[j]["pose"][3], records[j]["pose"][7], records[j]["pose"][11]])
                graph.add_edge(rec["image_id"], records[j]["image_id"], weight=float(np.linalg.norm(p - q)))
    return graph


def report(name: str, ours: float, baseline: float, unit: str = "s") -> None:
    print(f"{name}: {ours:.4f} {unit} (straightforward version {baseline:.4f} {unit}, {baseline / ours:.1f}x faster)")
