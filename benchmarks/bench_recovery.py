"""One frontier selection with 50 nodes in the action memory and a 10-entity instruction, and one memory update.

Baseline, measured in the same run: the same computation written straightforwardly, the memory as a networkx
DiGraph, shortest paths with networkx, DTW as a Python double loop per frontier. Both must rank the frontiers the
same way.

    python benchmarks/bench_recovery.py
"""

import math
import time

import networkx as nx
import numpy as np

from stratxplore.recovery import ActionMemory, SceneObjectMemory, ScoreConfig, select_frontier

DIM, N_VISITED, N_ENTITIES = 384, 20, 10


def build(rng):
    """A walk that visits 20 nodes and sees 30 more frontiers: 50 nodes in memory."""
    memory, nxg = ActionMemory(DIM), nx.DiGraph()
    scene = SceneObjectMemory(DIM)
    steps = []
    for t in range(N_VISITED):
        node = f"v{t}"
        frontiers = [f"f{t}a", f"f{t}b"][: 2 if t < 10 else 1]
        cands = ([f"v{t + 1}"] if t + 1 < N_VISITED else []) + frontiers
        if t > 0:
            cands.append(f"v{t - 1}")
        # The planner likes one frontier per step: most frontiers pass the S_act > 0.5 gate and get aligned,
        # the expensive case.
        scores = rng.random(len(cands)) * 0.2
        scores[cands.index(frontiers[0])] = 1.0
        lengths = rng.uniform(0.5, 3, len(cands))
        know = rng.normal(size=DIM)
        cand_know = rng.normal(size=(len(cands), DIM))
        steps.append((t, node, cands, scores, lengths, know, cand_know))
    return memory, nxg, scene, steps


def straightforward_observe(g, t, node, cands, scores, lengths, know, cand_know):
    g.add_node(node, t_obs=t, visited=True, knowledge=know)
    total = scores.sum()
    for c, s, w, k in zip(cands, scores / total, lengths, cand_know):
        if c not in g:
            g.add_node(c, t_obs=t, visited=False, seen={})
        g.nodes[c]["t_obs"] = t
        g.add_edge(node, c, score=0.0 if g.nodes[c]["visited"] else float(s), length=float(w))
        g.add_edge(c, node, length=float(w), score=g.edges[c, node]["score"] if g.has_edge(c, node) else 0.0)
        if not g.nodes[c]["visited"]:
            g.nodes[c]["seen"][node] = k
    for u in list(g.predecessors(node)):
        if g.nodes[u]["visited"]:
            g.edges[u, node]["score"] = 0.0
            if g.has_edge(node, u):
                g.edges[node, u]["score"] = 0.0


def straightforward_select(g, scene_sum, entities, t, start, cfg):
    def knowledge(v):
        d = g.nodes[v]
        return d["knowledge"] if d["visited"] else sum(d["seen"].values(), np.zeros(DIM))

    def dtw(a, b):
        table = [[math.inf] * (len(b) + 1) for _ in range(len(a) + 1)]
        table[0][0] = 0.0
        for i in range(1, len(a) + 1):
            for j in range(1, len(b) + 1):
                cost = float(np.sqrt(((a[i - 1] - b[j - 1]) ** 2).sum()))
                table[i][j] = cost + min(table[i - 1][j], table[i][j - 1], table[i - 1][j - 1])
        return table[-1][-1]

    # Paths may only pass through visited nodes.
    walkable = nx.Graph()
    for u, v, d in g.edges(data=True):
        if g.nodes[u]["visited"] or g.nodes[v]["visited"]:
            walkable.add_edge(u, v, weight=d["length"])
    out = []
    frontiers = [v for v, d in g.nodes(data=True) if not d["visited"] and d["t_obs"] < t]
    for f in frontiers:
        act = sum(g.edges[u, f]["score"] for u in g.predecessors(f))
        rec = math.exp(cfg.gamma * (g.nodes[f]["t_obs"] - t))
        k = knowledge(f)
        cos = float(k @ scene_sum) / (np.linalg.norm(k) * np.linalg.norm(scene_sum))
        nov = cfg.novelty_cap if cos <= 1 / cfg.novelty_cap else 1 / cos
        align = 0.0
        if act > cfg.alignment_min_action:
            sub = walkable.subgraph([v for v in walkable if g.nodes[v]["visited"] or v == f])
            path = nx.dijkstra_path(sub, start, f)
            align = math.exp(-dtw([knowledge(v) for v in path], entities) / (len(path) * len(entities)))
        out.append((act * rec * (nov + align), f))
    return [f for _, f in sorted(out, key=lambda x: -x[0])]


def main():
    rng = np.random.default_rng(0)
    memory, nxg, scene, steps = build(rng)
    cfg = ScoreConfig()
    t0 = time.perf_counter()
    for s in steps:
        memory.observe(*s)
    t_update = (time.perf_counter() - t0) / len(steps)
    t0 = time.perf_counter()
    for s in steps:
        straightforward_observe(nxg, *s)
    t_update_nx = (time.perf_counter() - t0) / len(steps)
    for s in steps:
        scene.update(s[5])
    entities = rng.normal(size=(N_ENTITIES, DIM))
    t = N_VISITED
    current = f"v{N_VISITED - 1}"
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        sel = select_frontier(memory, scene, entities, t, "v0", current, cfg)
    t_sel = (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(5):
        ranking = straightforward_select(nxg, scene.total, entities, t, "v0", cfg)
    t_sel_nx = (time.perf_counter() - t0) / 5
    assert [f.node for f in sel.ranked] == ranking, "the two versions rank differently"
    aligned = sum(f.alignment > 0 for f in sel.ranked)
    print(f"memory: {len(memory)} nodes ({N_VISITED} visited), {len(sel.ranked)} frontiers ranked, {aligned} aligned "
          f"against {N_ENTITIES} entities; both versions give the same ranking")
    print(f"frontier selection: {t_sel * 1e3:.3f} ms (straightforward networkx version {t_sel_nx * 1e3:.3f} ms, "
          f"{t_sel_nx / t_sel:.1f}x faster)")
    print(f"memory update per step: {t_update * 1e3:.4f} ms (straightforward {t_update_nx * 1e3:.4f} ms, "
          f"{t_update_nx / t_update:.1f}x faster)")


if __name__ == "__main__":
    main()
