"""Shared helpers for the benchmarks: one-core pinning, timing, straightforward networkx graphs, a training run
to time, and an earlier commit's code to time against."""

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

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


REPO = Path(__file__).resolve().parents[1]


def run_script(script: str, *args, root: Path = REPO) -> dict:
    """Run ``script`` in a fresh Python process on the package under ``root``/src; its last line of output, as JSON
    (it must hold ``"code"``: the package's file, which says which code ran)."""
    out = subprocess.run([sys.executable, "-c", script, *map(str, args)], cwd=root, check=True, capture_output=True,
                         text=True, env={**os.environ, "PYTHONPATH": str(root / "src")})
    result = json.loads(out.stdout.strip().splitlines()[-1])
    if not Path(result["code"]).is_relative_to(root):
        raise RuntimeError(f"the script ran {result['code']}, not the package under {root}")
    return result


class Worktree:
    """A git worktree of ``rev`` (removed on exit), whose package ``run`` runs scripts on."""

    def __init__(self, rev: str):
        self.rev, self.tmp = rev, tempfile.TemporaryDirectory()
        self.tree = Path(self.tmp.name) / "baseline"
        subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "--quiet", str(self.tree), rev],
                       check=True)

    def run(self, script: str, *args) -> dict:
        return run_script(script, *args, root=self.tree)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(self.tree)], check=False)
        self.tmp.cleanup()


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
        from stratxplore.train.trainer import available_cores, fast_bfloat16, make_optimizer, make_views

        self.config = config
        torch.set_num_threads(config.runtime.threads or available_cores())
        source = DataSource.resolve()
        self.graphs = GraphStore(source)
        self.episodes = load_task("r2r", "train", source, self.graphs)
        random.Random(0).shuffle(self.episodes)
        torch.manual_seed(0)
        self.model = StratXplorePlanner(config.model)
        self.policy = NeuralPolicy(self.model, make_views(config, source).views, self.graphs)
        self.opt = make_optimizer([p for p in self.model.parameters() if p.requires_grad], config)
        self.model.train()
        self.bf16 = fast_bfloat16(torch.device("cpu")) if config.runtime.bf16 is None else config.runtime.bf16
        self.cache = TeacherCache(config.runtime.teacher_cache_mb) if config.runtime.teacher_cache_mb else None

    def shards(self, n: int) -> list:
        """(seed, batch) for the first ``n`` episodes, in batches of the config's size."""
        b = self.config.optim.batch_size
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
