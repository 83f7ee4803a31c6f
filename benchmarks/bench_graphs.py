"""Building the distance tables (all-pairs geodesics and shortest paths) for all 90 scans, and loading them cached.

Baseline, measured in the same run: networkx's all-pairs Dijkstra (distances and paths), as the R4R generator does.

    python benchmarks/bench_graphs.py [--scans N]
"""

import argparse
import tempfile
import time

import networkx as nx
from _common import nx_graph, pin_one_core, report

from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--scans", type=int, default=90)
    args = parser.parse_args()
    pin_one_core()
    source = DataSource.resolve()
    scans = source.scans()[: args.scans]
    with tempfile.TemporaryDirectory() as cache:
        t = time.perf_counter()
        store = GraphStore(source, cache_dir=cache)
        nodes = sum(len(store[s]) for s in scans)
        t_build = time.perf_counter() - t
        t = time.perf_counter()
        store = GraphStore(source, cache_dir=cache)
        [store[s] for s in scans]
        t_cached = time.perf_counter() - t
    t = time.perf_counter()
    for s in scans:
        dict(nx.all_pairs_dijkstra(nx_graph(source, s)))
    t_base = time.perf_counter() - t
    print(f"{len(scans)} scans, {nodes} viewpoints (parsing the compressed connectivity included in both)")
    report("build distance tables (scipy csgraph) and write the cache", t_build, t_base)
    print(f"load from the cache: {t_cached:.3f} s ({t_build / t_cached:.1f}x faster than building)")


if __name__ == "__main__":
    main()
