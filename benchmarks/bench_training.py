"""Training cost of a config on this machine: seconds per imitation-learning batch, peak memory, parameters, and
the time of a full val_unseen evaluation.

Baseline, measured in the same run: the same batches with the text encoder fine-tuned (not frozen and cached).

    python benchmarks/bench_training.py [--config configs/default.yaml] [--batches 20] [--no-eval]
"""

import argparse
import random
import resource
import time
from dataclasses import replace

import torch

from stratxplore.agents.neural import NeuralPolicy
from stratxplore.agents.policy import PolicyAgent
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore
from stratxplore.env.tasks import load_task
from stratxplore.eval.runner import run_agent
from stratxplore.model import StratXplorePlanner
from stratxplore.train.config import load_config
from stratxplore.train.imitation import imitation_loss
from stratxplore.train.trainer import make_views


def seconds_per_batch(config, observations, graphs, episodes, batches: int) -> float:
    torch.manual_seed(0)
    model = StratXplorePlanner(config.model)
    policy = NeuralPolicy(model, observations.views, graphs)
    opt = torch.optim.AdamW([p for p in model.parameters() if p.requires_grad], lr=config.lr)
    rng = random.Random(0)
    times = []
    for b in range(batches + 1):
        shard = episodes[b * config.batch_size:(b + 1) * config.batch_size]
        t = time.perf_counter()
        loss, _ = imitation_loss(policy, shard, graphs, max_steps=config.max_steps, teacher_prob=1.0,
                                 loss_lambda=config.loss_lambda, d_max=config.d_max, rng=rng)
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t)
    return sum(times[1:]) / batches, model  # the first batch warms up


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="configs/default.yaml")
    parser.add_argument("--batches", type=int, default=20)
    parser.add_argument("--no-eval", action="store_true")
    args = parser.parse_args()
    config = load_config(args.config)
    source = DataSource.resolve()
    graphs = GraphStore(source)
    observations = make_views(config, source)
    episodes = load_task("r2r", "train", source, graphs)
    random.Random(0).shuffle(episodes)
    frozen, model = seconds_per_batch(config, observations, graphs, episodes, args.batches)
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    total = sum(p.numel() for p in model.parameters())
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    epoch = frozen * len(episodes) / config.batch_size / 60
    print(f"{args.config}: {frozen:.3f} s per batch of {config.batch_size} (one IL epoch over {len(episodes)} "
          f"instructions: {epoch:.1f} min); {trainable / 1e6:.2f} M trainable parameters of {total / 1e6:.2f} M; "
          f"peak memory {peak:.0f} MB")
    if config.model.freeze_text:
        tuned, _ = seconds_per_batch(replace(config, model=replace(config.model, freeze_text=False)), observations,
                                     graphs, episodes, max(3, args.batches // 4))
        print(f"with the text encoder fine-tuned instead: {tuned:.3f} s per batch ({tuned / frozen:.1f}x slower)")
    if not args.no_eval:
        val = load_task("r2r", "val_unseen", source, graphs)
        t = time.perf_counter()
        run_agent(PolicyAgent(NeuralPolicy(model, observations.views, graphs)), val, graphs,
                  max_steps=config.max_steps, progress=False)
        print(f"full val_unseen evaluation ({len(val)} episodes): {(time.perf_counter() - t) / 60:.2f} min")


if __name__ == "__main__":
    main()
