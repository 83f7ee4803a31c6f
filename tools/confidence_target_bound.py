"""How well could a perfect recovery-confidence head detect being on course, for each training target? Over the
planner's greedy steps on a split, the ROC AUC (as `study confidence` computes it) of the largest *target* over the
candidates, for the progress, paper and remaining-path targets.

    python tools/confidence_target_bound.py [--checkpoint C] [--split val_seen] [--episodes 300]

The steps depend on the planner only, not on its confidence head.
"""

import argparse

import numpy as np

from stratxplore.agents.neural import NeuralPolicy
from stratxplore.data.source import DataSource
from stratxplore.env.graph import GraphStore
from stratxplore.experiments.confidence_study import roc_auc
from stratxplore.experiments.step_log import greedy_decisions, split_sample
from stratxplore.recovery.targets import (
    confidence_targets,
    off_course,
    progress_targets,
    remaining_targets,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="results/checkpoints/default.weights.pt")
    parser.add_argument("--split", default="val_seen")
    parser.add_argument("--episodes", type=int, default=300, help="the fixed sample the trainer validates on")
    args = parser.parse_args()
    source = DataSource.resolve()
    graphs = GraphStore(source)
    policy = NeuralPolicy.from_checkpoint(args.checkpoint, source, graphs)
    episodes = split_sample(source, graphs, args.split, args.episodes)
    rows = []
    for o, out, ref, remaining in greedy_decisions(policy, episodes, graphs, progress=False):
        d, cands = graphs[o.scan].distances, [c.ix for c in o.candidates]
        if not cands:
            continue
        to_remaining = d[cands][:, remaining].min(1)
        rows.append((not off_course(d[o.node, remaining].min()),
                     progress_targets(d[o.node, cands], d[cands, ref[-1]], d[o.node, ref[-1]], to_remaining).max(),
                     confidence_targets(d[cands][:, ref].min(1)).max(), remaining_targets(to_remaining).max(),
                     out.confidences.max()))
    table = np.array(rows, float)
    on = table[:, 0] > 0
    print(f"{args.split}: {len(table)} steps, {100 * (1 - on.mean()):.1f}% off course")
    print("| largest over the candidates | ROC AUC (on course) | mean |\n|---|---:|---:|")
    for k, name in enumerate(["progress target", "paper target", "remaining target", "the head's S_conf"], 1):
        print(f"| {name} | {roc_auc(table[:, k], on):.4f} | {table[:, k].mean():.3f} |")


if __name__ == "__main__":
    main()
