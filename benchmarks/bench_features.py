"""Observation features: building every viewpoint's view features, reading them back, and one BEV grid.

Baselines, measured in the same run: per-box Python loops for the pooling, plain per-key h5py reads for the
store, per-object Python loops for the grid.

    python benchmarks/bench_features.py [--embedding minilm|glove]
"""

import argparse
import math
import random
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np

from stratxplore.data.objects import load_objects
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore
from stratxplore.features.build import ObjectVocabulary, build_view_features
from stratxplore.features.embeddings import make_embedder
from stratxplore.features.scene import SceneObjects
from stratxplore.features.store import FeatureStore
from stratxplore.features.view_features import view_features


def pooled_by_loops(objs, rows, vectors):
    out = np.zeros((36, vectors.shape[1] + 1), np.float32)
    for v in range(36):
        total, acc = 0.0, np.zeros(vectors.shape[1])
        for o in objs:
            for view, box in zip(o.views, o.boxes):
                if view == v:
                    acc += box[2] * box[3] * vectors[rows[o.name]]
                    total += box[2] * box[3]
        if total:
            out[v, :-1] = acc / total
        out[v, -1] = total / (640 * 480)
    return out


def bev_by_loops(builder, node, heading):
    g, cfg = builder.graph, builder.config
    half, feats, counts = cfg.size // 2, {}, {}
    floor = g.positions[node, 2] - g.heights[node]
    for p, vec in zip(builder.objects.positions, builder.vectors):
        dx, dy = p[0] - g.positions[node, 0], p[1] - g.positions[node, 1]
        right, fwd = dx * math.cos(heading) - dy * math.sin(heading), dx * math.sin(heading) + dy * math.cos(heading)
        col, row = math.floor(right / cfg.cell + 0.5) + half, half - math.floor(fwd / cfg.cell + 0.5)
        if 0 <= col < cfg.size and 0 <= row < cfg.size and cfg.floor_band[0] <= p[2] - floor <= cfg.floor_band[1]:
            feats[row, col] = feats.get((row, col), 0) + vec
            counts[row, col] = counts.get((row, col), 0) + 1
    return {k: v / counts[k] for k, v in feats.items()}


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--embedding", default="minilm", choices=["minilm", "glove"])
    args = parser.parse_args()
    source = DataSource.resolve()
    embedder = make_embedder(args.embedding)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "views.h5"
        t = time.perf_counter()
        stats = build_view_features(source, embedder, out, progress=False)
        t_build = time.perf_counter() - t

        objects = load_objects(source)
        vocab = ObjectVocabulary(objects, embedder)
        sample = random.Random(0).sample(sorted(objects), 300)
        t = time.perf_counter()
        fast = [view_features(objects[k], vocab.rows, vocab.vectors) for k in sample]
        t_fast = time.perf_counter() - t
        t = time.perf_counter()
        slow = [pooled_by_loops(objects[k], vocab.rows, vocab.vectors) for k in sample]
        t_slow = time.perf_counter() - t
        assert all(np.allclose(a, b, atol=1e-5) for a, b in zip(fast, slow))
        print(f"build all {stats['viewpoints']} viewpoints ({args.embedding}, D={stats['dim']}): {t_build:.1f} s; "
              f"pooling {t_fast / len(sample) * 1e3:.3f} ms/viewpoint vs {t_slow / len(sample) * 1e3:.3f} ms with "
              f"Python loops ({t_slow / t_fast:.1f}x)")

        store = FeatureStore(out)
        rng = random.Random(0)
        batches = [rng.sample(store.keys, 64) for _ in range(100)]
        for b in batches:
            store.get_many(b)  # first touch: page in and check each key once
        t = time.perf_counter()
        for b in batches:
            store.get_many(b)
        t_store = (time.perf_counter() - t) / (100 * 64)
        with h5py.File(out, "r") as f:
            t = time.perf_counter()
            for b in batches:
                np.stack([f[k][()] for k in b])
            t_h5 = (time.perf_counter() - t) / (100 * 64)
        print(f"read one viewpoint (batches of 64, memory-mapped): {t_store * 1e6:.1f} us vs {t_h5 * 1e6:.1f} us "
              f"with per-key h5py reads ({t_h5 / t_store:.1f}x)")
        store.close()

    graphs = GraphStore(source)
    scene = SceneObjects(source, graphs)
    scan = max(graphs, key=lambda s: len(scene[s].ids))
    builder = scene.bev_builder(scan, embedder)
    nodes = list(range(len(graphs[scan])))
    t = time.perf_counter()
    for n in nodes:
        builder.build(n, 1.0)
    t_bev = (time.perf_counter() - t) / len(nodes)
    t = time.perf_counter()
    for n in nodes:
        bev_by_loops(builder, n, 1.0)
    t_loop = (time.perf_counter() - t) / len(nodes)
    print(f"BEV grid for one step ({scan}, {len(scene[scan].ids)} placed objects): {t_bev * 1e3:.3f} ms vs "
          f"{t_loop * 1e3:.3f} ms with Python loops ({t_loop / t_bev:.1f}x)")


if __name__ == "__main__":
    main()
