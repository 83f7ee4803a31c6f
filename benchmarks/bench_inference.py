"""Rollout throughput of a trained agent: episodes per second of ``neural`` or ``stratxplore`` on a fixed sample of
val_unseen with the committed checkpoint, against the code of an earlier commit (by default the last one before the
inference caches: the instruction's adapted tokens recomputed at every step, the known graph built twice per step)
on the same checkpoint, episodes and machine.

    python benchmarks/bench_inference.py [--agent stratxplore] [--episodes 400] [--baseline-rev 41d1103] [--rounds 3]

Both sides run the same script in a fresh process (the baseline from a git worktree of REV), which builds the agent
(not timed), then times ``run_agent``; they must return the same trajectories, which the script compares by digest.
``--rounds R`` alternates the two R times and reports the median ratio (the machine's speed drifts within minutes).
"""

import argparse
import statistics

from _common import REPO, Worktree, run_script

BASELINE_REV = "41d1103"  # the last commit before the inference caches

# Runs on either commit's package: the API it uses did not change between them.
SCRIPT = """
import hashlib, json, sys, time
import stratxplore
from stratxplore.agents.factory import AgentFactory, AgentOptions
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore
from stratxplore.env.tasks import fixed_sample, load_task
from stratxplore.eval.runner import run_agent

name, n, checkpoint = sys.argv[1], int(sys.argv[2]), sys.argv[3]
source = DataSource.resolve()
graphs = GraphStore(source)
episodes = fixed_sample(load_task("r2r", "val_unseen", source, graphs), n)
agent = AgentFactory(source, graphs, AgentOptions(checkpoint=checkpoint)).make(name)
start = time.perf_counter()
trajectories = run_agent(agent, episodes, graphs, max_steps=15, progress=False)
seconds = time.perf_counter() - start
digest = hashlib.sha1(json.dumps(trajectories, sort_keys=True).encode()).hexdigest()
print(json.dumps({"episodes_per_s": len(episodes) / seconds, "digest": digest, "code": stratxplore.__file__}))
"""


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--agent", default="stratxplore", choices=["neural", "stratxplore"])
    parser.add_argument("--episodes", type=int, default=400)
    parser.add_argument("--checkpoint", default=str(REPO / "results" / "checkpoints" / "default.weights.pt"))
    parser.add_argument("--baseline-rev", default=BASELINE_REV, help="the commit whose code is the baseline")
    parser.add_argument("--rounds", type=int, default=1, help="baseline and ours alternated this many times")
    args = parser.parse_args()
    rounds = []
    with Worktree(args.baseline_rev) as baseline:
        for _ in range(args.rounds):
            theirs = baseline.run(SCRIPT, args.agent, args.episodes, args.checkpoint)
            ours = run_script(SCRIPT, args.agent, args.episodes, args.checkpoint)
            if ours["digest"] != theirs["digest"]:
                raise RuntimeError(f"the trajectories differ from those of {args.baseline_rev}")
            rounds.append((theirs["episodes_per_s"], ours["episodes_per_s"]))
    ratios = [ours / theirs for theirs, ours in rounds]
    print(f"{args.agent} on {args.episodes} val_unseen episodes (the same trajectories on both): "
          + ", ".join(f"{theirs:.1f} -> {ours:.1f}" for theirs, ours in rounds)
          + f" episodes/s ({args.baseline_rev} -> this tree); ratio median {statistics.median(ratios):.2f}x "
          f"(min {min(ratios):.2f}x, max {max(ratios):.2f}x)")


if __name__ == "__main__":
    main()
