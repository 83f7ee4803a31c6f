"""The layers on packed tokens, paired: imitation-learning episodes per second of a config with the current code
(row-wise maps, projections and FFNs, on the real tokens only; ``packing.Tokens``) against the code of an earlier
commit (by default the last one before it: every padded token of the graph, the panorama and the instruction
went through them) on the same config, episodes and machine.

    python benchmarks/bench_packing.py [--config configs/default.yaml] [--episodes 512] [--baseline-rev 59c303d]
                                       [--rounds 3]

Both sides run the same script in a fresh process (the baseline from a git worktree of REV, with that commit's
own ``ImitationBench``), which times a second pass over the episodes (text encodings and teacher-forced rows
cached, as from a run's second epoch), then counts the products of the first 8 batches (``FlopCounterMode``).
``--rounds R`` alternates the two R times and reports the median ratio. ``--baseline-rev 98d4dd4`` measures a later
change to the same path: the batch's instructions encoded and projected once for all the groups of rows;
``--baseline-rev 3683f29`` the feature maps run once per distinct row and the keys and values kept apart.
"""

import argparse
import statistics

from _common import REPO, Worktree, run_script

BASELINE_REV = "59c303d"  # the last commit before the packed tokens

# Runs on either commit's package and benchmarks folder: the API it uses did not change between them.
SCRIPT = """
import json, sys, time
from torch.utils.flop_counter import FlopCounterMode
sys.path.insert(0, "benchmarks")
from _common import ImitationBench
import stratxplore
from stratxplore.train.config import load_config

config, n = load_config(sys.argv[1]), int(sys.argv[2])
bench = ImitationBench(config)
shards = bench.shards(n)
bench.train(shards)  # the first pass fills the caches
start = time.perf_counter()
bench.train(shards)
rate = len(shards) * config.optim.batch_size / (time.perf_counter() - start)
counter = FlopCounterMode(display=False)  # after the timing: counting slows every operation
with counter:
    bench.train(shards[:8])
print(json.dumps({"episodes_per_s": rate, "gflop_per_batch": counter.get_total_flops() / len(shards[:8]) / 1e9,
                  "code": stratxplore.__file__}))
"""


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--config", default="configs/default.yaml")
    parser.add_argument("--episodes", type=int, default=512)
    parser.add_argument("--baseline-rev", default=BASELINE_REV)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    config = str((REPO / args.config).resolve())
    rounds = []
    with Worktree(args.baseline_rev) as baseline:
        for _ in range(args.rounds):
            base, new = baseline.run(SCRIPT, config, args.episodes), run_script(SCRIPT, config, args.episodes)
            theirs, ours = base["episodes_per_s"], new["episodes_per_s"]
            rounds.append((theirs, ours))
            print(f"{args.baseline_rev} {theirs:.1f} -> current {ours:.1f} episodes/s ({ours / theirs:.2f}x); "
                  f"{base['gflop_per_batch']:.1f} -> {new['gflop_per_batch']:.1f} GFLOP a batch (forward and "
                  f"backward, the first 8)", flush=True)
    ratios = [ours / theirs for theirs, ours in rounds]
    print(f"{args.config}, {args.episodes} episodes, {args.rounds} rounds: median {statistics.median(ratios):.2f}x "
          f"the code of {args.baseline_rev} (min {min(ratios):.2f}x, max {max(ratios):.2f}x)")


if __name__ == "__main__":
    main()
