"""The kidnapping study of one agent: ``kidnap_runs`` (the steps before each kidnap taken once, continuations to the
same node shared) against its plain definition, the baseline run and one ``run_kidnapped`` per scenario and seed,
on the same agent, episodes and machine, in this process. Both must give the same trajectories: the script counts
those that differ (it should print 0; a different batch can change a planner score in its last bits).

    python benchmarks/bench_kidnap.py [--agent stratxplore] [--episodes 300] [--seeds 0 1 2]

The instructions are encoded once before timing (both sides would otherwise pay it in their first run).
"""

import argparse
import time

from _common import REPO

from stratxplore.agents.factory import AgentFactory, AgentOptions
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore
from stratxplore.env.tasks import fixed_sample, load_task
from stratxplore.eval.runner import run_agent
from stratxplore.experiments.kidnap import SCENARIOS, kidnap_runs, run_kidnapped


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--agent", default="stratxplore",
                        choices=["heuristic", "heuristic+recovery", "neural", "stratxplore"])
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--checkpoint", default=str(REPO / "results" / "checkpoints" / "default.weights.pt"))
    args = parser.parse_args()
    source = DataSource.resolve()
    graphs = GraphStore(source)
    episodes = fixed_sample(load_task("r2r", "val_unseen", source, graphs), args.episodes)
    agent = AgentFactory(source, graphs, AgentOptions(checkpoint=args.checkpoint)).make(args.agent)
    runs = [(s, seed) for s in SCENARIOS for seed in args.seeds]
    run_agent(agent, episodes, graphs, max_steps=15, progress=False)  # the text encodings, for both

    start = time.perf_counter()
    plain = [run_agent(agent, episodes, graphs, max_steps=15, progress=False)]
    plain += [run_kidnapped(agent, episodes, graphs, s, seed, progress=False) for s, seed in runs]
    theirs = time.perf_counter() - start
    start = time.perf_counter()
    baseline, kidnapped = kidnap_runs(agent, episodes, graphs, runs, progress=False)
    ours = time.perf_counter() - start
    forked = [baseline] + [kidnapped[r] for r in runs]
    differ = sum(a != b for run_a, run_b in zip(plain, forked) for a, b in zip(run_a, run_b))
    print(f"{args.agent}, {len(runs) + 1} runs of {len(episodes)} val_unseen episodes: one run per scenario and "
          f"seed {theirs:.1f} s, kidnap_runs {ours:.1f} s, ratio {theirs / ours:.2f}x; trajectories that differ: "
          f"{differ} of {len(episodes) * (len(runs) + 1)}")


if __name__ == "__main__":
    main()
