"""The padding of rows under bfloat16 autocast, paired: ``packing.on_grid_rows`` (cast before padding, one pad and
one cut per chain of products) against the padding it replaced (float32 rows padded with ``F.pad`` at every
product), in interleaved rounds of training batches of the default config in one process, so that the machine's
drift reaches both alike.

    python benchmarks/bench_padding.py [--rounds 10] [--batches 4]

Prints the median episodes/s of each and in how many rounds the current padding was the faster.
"""

import argparse
import statistics
import time

import torch
import torch.nn.functional as F
from _common import ImitationBench

import stratxplore.model.layers as layers
import stratxplore.model.packing as packing
from stratxplore.train.config import load_config

CURRENT = packing.on_grid_rows, packing.padded_linear


def previous_linear(x, weight, bias=None):
    """The padding before ``on_grid_rows``: float32 rows zero-padded by ``F.pad`` at each product."""
    if not torch.is_autocast_enabled(x.device.type):
        return F.linear(x, weight, bias)
    flat = x.reshape(-1, x.shape[-1])
    m = flat.shape[0]
    pad = packing.grid_rows(m) - m
    out = F.linear(F.pad(flat, (0, 0, 0, pad)) if pad else flat, weight, bias)[:m]
    return out.reshape(*x.shape[:-1], weight.shape[0])


def use(padding: str):
    chosen = ((lambda fn, x: fn(x)), previous_linear) if padding == "previous" else CURRENT
    for module in (layers, packing):  # the layers call them, and so does packing's Linear
        module.on_grid_rows, module.padded_linear = chosen


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="configs/default.yaml")
    parser.add_argument("--rounds", type=int, default=10)
    parser.add_argument("--batches", type=int, default=4, help="training batches per configuration and round")
    args = parser.parse_args()
    config = load_config(args.config)
    bench = ImitationBench(config)
    shards = bench.shards(5 * args.batches * config.optim.batch_size)
    bench.train(shards)  # text encodings and teacher-forced rows cached, as from a run's second epoch
    rates = {"previous": [], "current": []}
    for r in range(args.rounds):
        start = (r * args.batches) % len(shards)
        batch_shards = shards[start:start + args.batches]
        for padding in ("previous", "current") if r % 2 == 0 else ("current", "previous"):
            use(padding)
            t = time.perf_counter()
            bench.train(batch_shards)
            rates[padding].append(len(batch_shards) * config.optim.batch_size / (time.perf_counter() - t))
    use("current")
    faster = sum(c > p for c, p in zip(rates["current"], rates["previous"]))
    previous, current = statistics.median(rates["previous"]), statistics.median(rates["current"])
    print(f"previous padding: {previous:.1f} episodes/s, current: {current:.1f} episodes/s (medians of "
          f"{args.rounds} rounds of {args.batches} batches of {config.optim.batch_size}), {current / previous:.2f}x; "
          f"the "
          f"current faster in {faster} of {args.rounds} rounds")


if __name__ == "__main__":
    main()
