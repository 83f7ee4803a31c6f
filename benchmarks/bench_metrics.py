"""Evaluating all R2R val_unseen episodes (random-walk trajectories), nDTW and CLS included, on one core.

Both versions start from the parsed connectivity of the split's scans and build their own distance tables.
Baseline, measured in the same run: the straightforward version the R2R/R4R evaluation scripts use,
a networkx graph and its all-pairs Dijkstra per scan, then per-episode Python loops over dict lookups.

    python benchmarks/bench_metrics.py
"""

import math

import networkx as nx
import numpy as np
from _common import best_of, pin_one_core, report

from stratxplore.agents import RandomWalkAgent, RandomWalkConfig
from stratxplore.data.connectivity import load_connectivity
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore, NavGraph
from stratxplore.env.tasks import load_task
from stratxplore.eval.evaluate import evaluate
from stratxplore.eval.runner import run_agent


def nx_from_connectivity(conn) -> nx.Graph:
    graph = nx.Graph()
    for a, b in zip(*np.nonzero(np.triu(conn.navigable))):
        graph.add_edge(conn.ids[a], conn.ids[b], weight=float(np.linalg.norm(conn.positions[a] - conn.positions[b])))
    return graph


def straightforward(predictions, episodes, conns):
    dists = {scan: dict(nx.all_pairs_dijkstra_path_length(nx_from_connectivity(c))) for scan, c in conns.items()}
    by_id = {ep.instr_id: ep for ep in episodes}
    totals = dict.fromkeys(("tl", "ne", "sr", "osr", "spl", "ndtw", "sdtw", "cls"), 0.0)
    for rec in predictions:
        ep = by_id[rec["instr_id"]]
        d = dists[ep.scan]
        path = [v for k, (v, _, _) in enumerate(rec["trajectory"]) if k == 0 or v != rec["trajectory"][k - 1][0]]
        ref, goal = list(ep.path), ep.path[-1]
        tl = sum(d[a][b] for a, b in zip(path[:-1], path[1:]))
        ne = d[path[-1]][goal]
        sr = float(ne < 3)
        totals["tl"] += tl
        totals["ne"] += ne
        totals["sr"] += sr
        totals["osr"] += float(min(d[p][goal] for p in path) < 3)
        totals["spl"] += sr * d[ref[0]][goal] / max(tl, d[ref[0]][goal], 0.01)
        m = np.full((len(path) + 1, len(ref) + 1), np.inf)
        m[0][0] = 0
        for i in range(1, len(path) + 1):
            for j in range(1, len(ref) + 1):
                m[i][j] = d[path[i - 1]][ref[j - 1]] + min(m[i - 1][j], m[i][j - 1], m[i - 1][j - 1])
        ndtw = math.exp(-m[-1][-1] / (3 * len(ref)))
        totals["ndtw"] += ndtw
        totals["sdtw"] += sr * ndtw
        pc = np.mean([math.exp(-min(d[r][p] for p in path) / 3) for r in ref])
        epl = pc * sum(d[a][b] for a, b in zip(ref[:-1], ref[1:]))
        totals["cls"] += pc * (epl / (epl + abs(epl - tl)) if epl + abs(epl - tl) > 0 else 1.0)
    return {k: v / len(predictions) * (1 if k in ("tl", "ne") else 100) for k, v in totals.items()}


def main():
    pin_one_core()
    source = DataSource.resolve()
    graphs = GraphStore(source, disk_cache=False)
    episodes = load_task("r2r", "val_unseen", source, graphs)
    predictions = run_agent(RandomWalkAgent(RandomWalkConfig(steps=8)), episodes, graphs, progress=False)
    scans = sorted({ep.scan for ep in episodes})
    conns = {scan: load_connectivity(source, scan) for scan in scans}

    def ours_end_to_end():
        built = {scan: NavGraph.from_connectivity(c) for scan, c in conns.items()}
        return evaluate(predictions, episodes, built).summary

    t_metrics, ours = best_of(lambda: evaluate(predictions, episodes, graphs).summary)
    t_ours, _ = best_of(ours_end_to_end)
    t_base, base = best_of(lambda: straightforward(predictions, episodes, conns))
    for k, v in base.items():
        assert abs(ours[k] - v) < 1e-6, (k, ours[k], v)
    print(f"{len(episodes)} val_unseen episodes, {sum(len(p['trajectory']) for p in predictions)} trajectory nodes; "
          "both versions give the same metrics")
    report("evaluate, distance tables built (csgraph) and metrics", t_ours, t_base)
    print(f"evaluate alone with the tables cached: {t_metrics:.4f} s")


if __name__ == "__main__":
    main()
