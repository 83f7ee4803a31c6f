"""Agent-steps per second of the batched environment without features (random moves, 64 episodes at a time).

Baseline, measured in the same run: a straightforward environment over networkx graphs that computes each
candidate's direction and view with Python math at every step, as the usual R2R envs do.

    python benchmarks/bench_env.py
"""

import math
import random
import time

from _common import nx_graph, pin_one_core

from stratxplore.data.source import DataSource
from stratxplore.env import BatchEnv, GraphStore
from stratxplore.env.tasks import load_task

STEPS = 20


class StraightforwardEnv:
    def __init__(self, graphs):
        self.graphs = graphs

    def reset(self, episodes):
        self.state = [[ep.scan, ep.start, ep.heading] for ep in episodes]
        return self.observe()

    def step(self, actions):
        for s, a in zip(self.state, actions):
            g = self.graphs[s[0]]
            p, q = g.nodes[s[1]]["position"], g.nodes[a]["position"]
            s[1], s[2] = a, math.atan2(q[0] - p[0], q[1] - p[1])
        return self.observe()

    def observe(self):
        obs = []
        for scan, vp, heading in self.state:
            g = self.graphs[scan]
            p = g.nodes[vp]["position"]
            cands = []
            for nb in g.neighbors(vp):
                q = g.nodes[nb]["position"]
                dx, dy, dz = q[0] - p[0], q[1] - p[1], q[2] - p[2]
                h, e = math.atan2(dx, dy), math.atan2(dz, math.hypot(dx, dy))
                view = min(range(36), key=lambda ix: math.hypot((h - (ix % 12) * math.pi / 6 + math.pi) % (2 * math.pi)
                                                                - math.pi, e - (ix // 12 - 1) * math.pi / 6))
                cands.append({"viewpointId": nb, "heading": (h - heading + math.pi) % (2 * math.pi) - math.pi,
                              "elevation": e, "distance": math.sqrt(dx * dx + dy * dy + dz * dz), "pointId": view})
            obs.append({"viewpoint": vp, "heading": heading, "candidate": cands})
        return obs


def drive(env, episodes, candidate_ids):
    rng = random.Random(0)
    steps = 0
    for start in range(0, len(episodes), 64):
        obs = env.reset(episodes[start:start + 64])
        for _ in range(STEPS):
            obs = env.step([rng.choice(candidate_ids(o)) for o in obs])
            steps += len(obs)
    return steps


def main():
    pin_one_core()
    source = DataSource.resolve()
    graphs = GraphStore(source)
    episodes = load_task("r2r", "val_unseen", source, graphs)[:1024]
    for ep in episodes:
        graphs[ep.scan].hops  # noqa: B018 -- the per-node tables are built once per scan, not per step
    nxg = {s: nx_graph(source, s) for s in {ep.scan for ep in episodes}}
    t = time.perf_counter()
    n = drive(BatchEnv(graphs), episodes, lambda o: [c.viewpoint_id for c in o.candidates])
    ours = n / (time.perf_counter() - t)
    t = time.perf_counter()
    n = drive(StraightforwardEnv(nxg), episodes, lambda o: [c["viewpointId"] for c in o["candidate"]])
    base = n / (time.perf_counter() - t)
    print(f"{n} agent-steps per run")
    print(f"BatchEnv: {ours:,.0f} agent-steps/s (straightforward version {base:,.0f}/s, {ours / base:.1f}x faster)")


if __name__ == "__main__":
    main()
