"""Shared helpers for the benchmarks: one-core pinning, timing, straightforward networkx graphs, a training run
to time."""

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


class ImitationBench:
    """A training run of ``config`` set up as the trainer sets it up (threads, seed, AdamW, bfloat16 where the CPU
    has it, the teacher-forced rows' cache), on the shuffled R2R train episodes, for timing its batches."""

    def __init__(self, config):
        import random

        import torch

        from stratxplore.agents.neural import NeuralPolicy
        from stratxplore.data.source import DataSource
        from stratxplore.env.graph import GraphStore
        from stratxplore.env.tasks import load_task
        from stratxplore.model import StratXplorePlanner
        from stratxplore.train.imitation import TeacherCache
        from stratxplore.train.trainer import available_cores, fast_bfloat16, make_views

        self.config = config
        torch.set_num_threads(config.threads or available_cores())
        source = DataSource.resolve()
        self.graphs = GraphStore(source)
        self.episodes = load_task("r2r", "train", source, self.graphs)
        random.Random(0).shuffle(self.episodes)
        torch.manual_seed(0)
        self.model = StratXplorePlanner(config.model)
        self.policy = NeuralPolicy(self.model, make_views(config, source).views, self.graphs)
        self.opt = torch.optim.AdamW([p for p in self.model.parameters() if p.requires_grad], lr=config.lr)
        self.model.train()
        self.bf16 = fast_bfloat16(torch.device("cpu")) if config.bf16 is None else config.bf16
        self.cache = TeacherCache(config.teacher_cache_mb) if config.teacher_cache_mb else None

    def shards(self, n: int) -> list:
        """(seed, batch) for the first ``n`` episodes, in batches of the config's size."""
        b = self.config.batch_size
        return [(i, self.episodes[i * b:(i + 1) * b]) for i in range(n // b)]

    def train(self, shards) -> None:
        """One update per (seed, batch) of ``shards``."""
        import torch

        from stratxplore.train.imitation import imitation_loss

        for seed, shard in shards:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
                loss, _ = imitation_loss(self.policy, shard, self.graphs, self.config, seed=seed, cache=self.cache)
            self.opt.zero_grad()
            loss.backward()
            self.opt.step()
