import pytest

from stratxplore.agents import RandomWalkAgent, RandomWalkConfig, ShortestPathAgent
from stratxplore.env.tasks import load_task
from stratxplore.eval.evaluate import evaluate
from stratxplore.eval.runner import run_agent


@pytest.mark.slow
@pytest.mark.parametrize("dataset, split", [("r2r", "val_unseen"), ("r2r", "val_seen"), ("r2r", "train"),
                                            ("r4r", "val_seen")])
def test_oracle_scores_100(source, graphs, dataset, split):
    episodes = load_task(dataset, split, source, graphs)
    report = evaluate(run_agent(ShortestPathAgent(graphs), episodes, graphs, progress=False), episodes, graphs,
                      require_all=True)
    assert report.summary["episodes"] == len(episodes)
    assert report.summary["sr"] == 100 and report.summary["ne"] == 0
    # SPL is d(R0, g) / max(TL, d(R0, g), 0.01): 1 for the oracle, except where the goal is the start
    # (some R4R paths loop back), where the formula gives 0 / 0.01 = 0.
    loops = {ep.instr_id for ep in episodes if ep.start == ep.goal}
    spl = [m["spl"] for iid, m in report.per_episode.items() if iid not in loops]
    assert min(spl) == pytest.approx(1, abs=1e-12)
    assert all(report.per_episode[iid]["spl"] == 0 for iid in loops)
    assert (len(loops) > 0) == (dataset == "r4r")


def test_random_walk_is_seeded_and_independent_of_batching(source, graphs):
    episodes = load_task("r2r", "val_seen", source, graphs)[:50]
    a = run_agent(RandomWalkAgent(RandomWalkConfig(seed=3)), episodes, graphs, batch_size=7, progress=False)
    b = run_agent(RandomWalkAgent(RandomWalkConfig(seed=3)), episodes, graphs, batch_size=50, progress=False)
    c = run_agent(RandomWalkAgent(RandomWalkConfig(seed=4)), episodes, graphs, batch_size=50, progress=False)
    assert a == b and a != c
    assert all(len(t["trajectory"]) == 6 for t in a)  # start + 5 moves
    report = evaluate(a, episodes, graphs)  # every move is between neighbours: passes the strict check
    assert 0 <= report.summary["sr"] < 50


@pytest.mark.slow
def test_the_neural_policy_scores_every_node_of_its_map(glove_obs, graphs, val_seen):
    """``node_scores`` (read by ``frontier_choice="planner"``): the planner's probability of every node of its map,
    the current one and each candidate after the first step, and they share one softmax with the stop token."""
    from conftest import tiny_policy
    from stratxplore.env.batch import BatchEnv

    policy = tiny_policy(glove_obs.views, graphs)
    env = BatchEnv(graphs)
    observations = env.reset(val_seen[:3])
    policy.reset(observations)
    for o, out in zip(observations, policy.evaluate(observations)):
        assert set(out.node_scores) == {o.viewpoint} | {c.viewpoint_id for c in o.candidates}
        assert 0 < sum(out.node_scores.values()) < 1  # the stop token has the rest
        if not out.stop:  # the policy's own move goes to the node it scores highest
            assert out.choice[-1] == max(out.node_scores, key=out.node_scores.get)
