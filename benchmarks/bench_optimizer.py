"""The optimizer step of the default planner: the trainer's fused AdamW (``train.trainer.make_optimizer``) against
the per-tensor loop it replaced, on the same trainable parameters and gradients, in interleaved rounds in one
process (the machine's drift reaches both alike).

    python benchmarks/bench_optimizer.py [--config configs/default.yaml] [--rounds 5] [--steps 20]

Prints the median milliseconds per step of each and their ratio.
"""

import argparse
import statistics
import time

import torch

from stratxplore.model import StratXplorePlanner
from stratxplore.train.config import load_config
from stratxplore.train.trainer import available_cores, make_optimizer


def ms_per_step(opt: torch.optim.Optimizer, steps: int) -> float:
    start = time.perf_counter()
    for _ in range(steps):
        opt.step()
    return (time.perf_counter() - start) / steps * 1000


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="configs/default.yaml")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=20, help="optimizer steps timed per round and side")
    args = parser.parse_args()
    config = load_config(args.config)
    torch.set_num_threads(config.runtime.threads or available_cores())
    torch.manual_seed(0)
    params = [p for p in StratXplorePlanner(config.model).parameters() if p.requires_grad]
    for p in params:
        p.grad = torch.randn_like(p)
    fused = make_optimizer(params, config)
    loop = torch.optim.AdamW(params, lr=config.optim.lr, weight_decay=config.optim.weight_decay, foreach=False)
    ms_per_step(fused, 2), ms_per_step(loop, 2)  # the optimizers' state, allocated outside the timing
    rounds = [(ms_per_step(loop, args.steps), ms_per_step(fused, args.steps)) for _ in range(args.rounds)]
    theirs, ours = (statistics.median(r[i] for r in rounds) for i in (0, 1))
    print(f"AdamW step over {sum(p.numel() for p in params) / 1e6:.2f} M trainable parameters, median of "
          f"{args.rounds} rounds: fused {ours:.1f} ms, per-tensor loop {theirs:.1f} ms, {theirs / ours:.1f}x faster")


if __name__ == "__main__":
    main()
