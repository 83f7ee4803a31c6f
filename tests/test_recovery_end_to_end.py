"""A real R2R episode in which the planner takes a wrong turn, loses confidence, and recovery brings it back."""

import numpy as np
import pytest

from stratxplore.agents.policy import PolicyOutput
from stratxplore.agents.recovery_agent import RecoveryAgent
from stratxplore.env.tasks import load_task
from stratxplore.eval.evaluate import evaluate
from stratxplore.eval.runner import run_agent
from stratxplore.features.provider import ObjectObservations


class WrongTurnPolicy:
    """Follows the reference path, except at the start, where it narrowly prefers a wrong neighbour; there it
    becomes unsure of every candidate."""

    name = "scripted"

    def __init__(self, episode, wrong):
        self.path, self.wrong = list(episode.path), wrong

    def reset(self, observations):
        pass

    def evaluate(self, observations):
        out = []
        for o in observations:
            ids = [c.viewpoint_id for c in o.candidates]
            n = len(ids)
            if o.viewpoint == self.wrong:  # lost: no candidate looks right
                out.append(PolicyOutput(np.full(n, 1 / n), np.full(n, 0.2), False))
                continue
            if o.viewpoint == self.path[-1]:
                out.append(PolicyOutput(np.full(n, 1 / n), np.ones(n), True))
                continue
            nxt = self.path[self.path.index(o.viewpoint) + 1]
            scores = np.full(n, 0.01)
            scores[ids.index(nxt)] = 0.4
            if o.viewpoint == self.path[0]:
                scores[ids.index(self.wrong)] = 0.5  # the mistake
            out.append(PolicyOutput(scores / scores.sum(), np.full(n, 0.9), False))
        return out


@pytest.fixture(scope="module")
def observations(source, minilm):
    return ObjectObservations(source, minilm)


def test_a_wrong_turn_is_recovered(source, graphs, observations):
    episodes = load_task("r2r", "val_seen", source, graphs)
    # An episode whose start has a neighbour off the reference path, and a path long enough to matter.
    ep = next(e for e in episodes
              if len(e.path) >= 5 and len(graphs[e.scan].neighbours[graphs[e.scan].node(e.start)]) >= 3)
    g = graphs[ep.scan]
    off = [g.ids[j] for j in g.neighbours[g.node(ep.start)] if g.ids[j] not in ep.path]
    wrong = max(off, key=lambda v: g.distance(v, ep.goal))
    agent = RecoveryAgent(WrongTurnPolicy(ep, wrong), observations)
    traj = run_agent(agent, [ep], graphs, progress=False)[0]["trajectory"]
    nodes = [t[0] for t in traj]
    assert nodes[:2] == [ep.start, wrong]  # the wrong turn was taken
    log = agent.logs[ep.instr_id]
    assert log.explorations == 1
    selection = log.decisions[0].selection
    assert selection.target == ep.path[1]  # the frontier the planner had liked, not a random one
    assert selection.ranked[0].action == pytest.approx(max(f.action for f in selection.ranked))
    assert nodes[2:4] == [ep.start, ep.path[1]]  # walked back through the start: every node recorded
    assert nodes[-1] == ep.goal
    assert evaluate([{"instr_id": ep.instr_id, "trajectory": traj}], [ep], graphs).summary["sr"] == 100
