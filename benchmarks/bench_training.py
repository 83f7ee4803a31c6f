"""Training throughput on this machine: imitation-learning episodes per second of a config, against the default
configuration and code of an earlier commit measured in the same run (by default the last one before the faster
training landed: batch 8, one planner forward per step, dropout in every sublayer), and peak memory.

    python benchmarks/bench_training.py [--config configs/default.yaml] [--episodes 256] [--baseline-rev REV]

The baseline runs from a git worktree of REV in a subprocess. Each times two passes over the same episodes: the
first as in a run's first epoch (nothing cached), the second as from the second epoch on (instruction encodings,
and here the teacher-forced rows of each path, cached). In a first epoch over R2R train the rows of two of a path's
three instructions are already cached, so it runs between the two figures.

``--rounds R`` alternates the two R times (a fresh baseline process, then one more cached pass of the config) and
reports the median of the R ratios of second passes: the machine's speed drifts by more than 15% within minutes,
and a ratio of neighbours in time is steadier than a ratio of two figures taken minutes apart.

Last, how far the config is from this machine's arithmetic: the products of one more cached pass (matrix products
and attention, counted by ``FlopCounterMode``) per episode, and the share of the measured pass they would take at
the rate of a large product of the FFN's shape timed in the same run, in the type the config trains in (float32,
or bfloat16 where the trainer uses it). The rest of the pass is what the products do not count: the attention
kernels' own overhead, copies, index and elementwise work.
"""

import argparse
import resource
import statistics
import time

import torch
from _common import ImitationBench, Worktree
from torch.utils.flop_counter import FlopCounterMode

from stratxplore.train.config import load_config
from stratxplore.train.trainer import available_cores

BASELINE_REV = "f37058e"  # the last commit before issue 9's training changes

# Runs in the baseline's worktree (its own package on the path): that commit's default config and API.
BASELINE = """
import json, random, resource, sys, time
import torch
import stratxplore
from stratxplore.agents.neural import NeuralPolicy
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore
from stratxplore.env.tasks import load_task
from stratxplore.model import StratXplorePlanner
from stratxplore.train.config import load_config
from stratxplore.train.imitation import imitation_loss
from stratxplore.train.trainer import make_views

n = int(sys.argv[1])
config = load_config("configs/default.yaml")
source = DataSource.resolve()
graphs = GraphStore(source)
episodes = load_task("r2r", "train", source, graphs)
random.Random(0).shuffle(episodes)
torch.manual_seed(0)
model = StratXplorePlanner(config.model)
policy = NeuralPolicy(model, make_views(config, source).views, graphs)
opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=config.optim.lr)
rng = random.Random(0)
model.train()
rates = []
for _ in range(2):
    start = time.perf_counter()
    for b in range(n // config.optim.batch_size):
        shard = episodes[b * config.optim.batch_size:(b + 1) * config.optim.batch_size]
        loss, _ = imitation_loss(policy, shard, graphs, max_steps=config.rollout.max_steps, teacher_prob=1.0,
                                 loss_lambda=config.loss.action_weight, d_max=config.loss.d_max, rng=rng)
        opt.zero_grad()
        loss.backward()
        opt.step()
    rates.append(n // config.optim.batch_size * config.optim.batch_size / (time.perf_counter() - start))
print(json.dumps({"episodes_per_s": rates[1], "first_pass": rates[0],
                  "batch_size": config.optim.batch_size, "threads": torch.get_num_threads(),
                  "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "code": stratxplore.__file__}))
"""


def timed_pass(bench: ImitationBench, shards) -> float:
    start = time.perf_counter()
    bench.train(shards)
    return len(shards) * bench.config.optim.batch_size / (time.perf_counter() - start)


def product_share(bench: ImitationBench, shards, episodes_per_s: float) -> str:
    """The products of one cached pass per episode, and the share of a pass at ``episodes_per_s`` they would take
    at the rate of a 4096 x 256 x 1024 product (the FFN's inner sizes) timed now, in the type the config trains in."""
    counter = FlopCounterMode(display=False)
    with counter:
        bench.train(shards)
    per_episode = counter.get_total_flops() / (len(shards) * bench.config.optim.batch_size)
    a, b = torch.randn(4096, 256), torch.randn(256, 1024)
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bench.bf16):
        a @ b
        start = time.perf_counter()
        for _ in range(20):
            a @ b
        rate = 20 * 2 * 4096 * 256 * 1024 / (time.perf_counter() - start)
    share = per_episode / rate * episodes_per_s
    return (f"products: {per_episode / 1e9:.2f} GFLOP an episode; at the {rate / 1e9:.0f} GFLOP/s of a 4096 x 256 x "
            f"1024 {'bfloat16' if bench.bf16 else 'float32'} product timed now they take {share:.0%} of the config's "
            f"pass (the products alone would allow {rate / per_episode:.0f} episodes/s)")


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="configs/default.yaml")
    parser.add_argument("--episodes", type=int, default=256, help="training episodes timed per configuration")
    parser.add_argument("--baseline-rev", default=BASELINE_REV, help="the commit whose default is the baseline")
    parser.add_argument("--rounds", type=int, default=1, help="baseline and config alternated this many times")
    args = parser.parse_args()
    config = load_config(args.config)
    with Worktree(args.baseline_rev) as baseline:
        base = baseline.run(BASELINE, args.episodes)
        bench = ImitationBench(config)
        shards = bench.shards(args.episodes)
        first, new = timed_pass(bench, shards), timed_pass(bench, shards)
        rounds = [(base, new)]
        for _ in range(args.rounds - 1):
            rounds.append((baseline.run(BASELINE, args.episodes), timed_pass(bench, shards)))
    trainable = sum(p.numel() for p in bench.model.parameters() if p.requires_grad)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"baseline {args.baseline_rev} default (batch {base['batch_size']}, {base['threads']} threads): "
          f"{base['episodes_per_s']:.1f} episodes/s (first pass {base['first_pass']:.1f}), peak memory "
          f"{base['peak_mb']:.0f} MB")
    print(f"{args.config} (batch {config.optim.batch_size}, recipe {config.rollout.recipe}, batched forward "
          f"{config.runtime.batched_forward}, bfloat16 {bench.bf16}, "
          f"{config.runtime.threads or available_cores()} threads): "
          f"{new:.1f} episodes/s, {new / base['episodes_per_s']:.2f}x the baseline; first pass {first:.1f}, "
          f"{first / base['first_pass']:.2f}x; {trainable / 1e6:.2f} M trainable parameters; peak memory {peak:.0f} MB")
    if args.rounds > 1:
        ratios = [ours / theirs["episodes_per_s"] for theirs, ours in rounds]
        print(f"{args.rounds} rounds, baseline then config: " + ", ".join(
            f"{theirs['episodes_per_s']:.1f} -> {ours:.1f}" for theirs, ours in rounds)
              + f" episodes/s; ratio median {statistics.median(ratios):.2f}x (min {min(ratios):.2f}x, "
              f"max {max(ratios):.2f}x)")
    print(product_share(bench, shards, statistics.median(ours for _, ours in rounds)))


if __name__ == "__main__":
    main()
