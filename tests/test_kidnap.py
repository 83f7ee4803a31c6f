"""The kidnapping protocol: each scenario's destinations obey its rule, the same seed gives the same kidnaps, and
a kidnapped episode has exactly one jump, at step k, after which every agent goes on."""

import json

import pytest

from conftest import NoObjects, make_graph
from stratxplore.agents.factory import AgentFactory, AgentOptions
from stratxplore.data.r2r import Episode
from stratxplore.eval.evaluate import evaluate
from stratxplore.eval.runner import run_agent
from stratxplore.experiments.kidnap import (
    SCENARIOS,
    destinations,
    draw,
    jump_leg,
    kidnap_markdown,
    kidnap_metrics,
    kidnap_outcomes,
    kidnap_runs,
    kidnap_step,
    kidnap_study,
    run_kidnapped,
)


@pytest.fixture
def ladder():
    """Two rows of five nodes 1 m apart, rungs between them: top v0..v4 (y = 0), bottom v5..v9 (y = 2.5), and v10
    hanging off v9."""
    points = [(x, 0, 0) for x in range(5)] + [(x, 2.5, 0) for x in range(5)] + [(4, 5, 0)]
    edges = [(i, i + 1) for i in range(4)] + [(i + 5, i + 6) for i in range(4)] + [(i, i + 5) for i in range(5)]
    return make_graph(points, edges + [(9, 10)])


def test_each_scenario_on_a_hand_made_graph(ladder):
    walked, reference = [0, 1, 6], [0, 1, 2, 3, 4]  # the agent left the reference at v1 for v6
    assert destinations("visited", ladder, walked, reference) == [0, 1]
    # Guiding: on the reference, not where it stands, more than 3 m from the goal v4.
    assert destinations("guiding", ladder, walked, reference) == [0]
    hops = destinations("3-hop", ladder, walked, reference)
    assert set(hops) == {5, 7, 8, 9}  # 1 to 3 hops from v0, v1 or v6, off the walk and the reference
    assert 10 not in hops  # four hops
    # Close: within 3 m of the reference, not on it, not adjacent to it: the bottom row is adjacent throughout.
    assert destinations("close", ladder, walked, reference) == []
    # With the reference v0-v1-v2: v4 is 2 m along the row from v2 and not adjacent to it; v8 is 3.5 m away.
    assert destinations("close", ladder, walked, [0, 1, 2], radius=3.0) == [4]
    with pytest.raises(ValueError, match="unknown kidnapping scenario"):
        destinations("teleport", ladder, walked, reference)


def test_no_scenario_sends_the_agent_to_the_node_it_stands_on(ladder):
    # Standing on v4, the one Close node of the reference v0-v1-v2: a kidnap there would move nobody.
    assert destinations("close", ladder, [0, 1, 2, 3, 4], [0, 1, 2]) == []
    for scenario in SCENARIOS:
        assert 4 not in destinations(scenario, ladder, [0, 1, 2, 3, 4], [0, 1, 2])


def test_each_scenario_on_real_episodes(val_seen, graphs):
    for ep in val_seen[:40]:
        graph = graphs[ep.scan]
        reference = [graph.node(v) for v in ep.path]
        walked = reference[:2] + [int(graph.neighbours[reference[1]][0])]
        goal = reference[-1]
        to_ref = graph.distances[:, reference].min(axis=1)
        beside = {int(j) for n in reference for j in graph.neighbours[n]}
        for scenario in SCENARIOS:
            for n in destinations(scenario, graph, walked, reference):
                if scenario == "visited":
                    assert n in walked and n != walked[-1]
                elif scenario == "guiding":
                    assert n in reference and n != walked[-1] and graph.distances[n, goal] > 3.0
                elif scenario == "3-hop":
                    assert n not in walked and n not in reference and 1 <= _hops(graph, walked, n) <= 3
                else:
                    assert to_ref[n] <= 3.0 and n not in reference and n not in beside


def test_no_destination_is_the_current_node_on_real_episodes(val_seen, graphs):
    """Walks that end on a node each scenario could otherwise draw (a Close node, a reference node): the agent is
    always moved somewhere else."""
    standing = 0
    for ep in val_seen[:60]:
        graph = graphs[ep.scan]
        reference = [graph.node(v) for v in ep.path]
        for n in destinations("close", graph, reference[:1], reference)[:3] + reference[1:3]:
            walked = [reference[0], n]
            for scenario in SCENARIOS:
                assert n not in destinations(scenario, graph, walked, reference), (ep.instr_id, scenario)
            standing += 1
    assert standing > 100


def _hops(graph, sources, target):
    seen, frontier, d = set(sources), set(sources), 0
    while frontier and target not in frontier:
        frontier = {int(j) for n in frontier for j in graph.neighbours[n]} - seen
        seen |= frontier
        d += 1
    return d if target in frontier else 99


def test_draws_are_seeded_by_instruction_and_seed():
    candidates = list(range(50))
    assert draw(candidates, "12_0", 0) == draw(candidates, "12_0", 0)
    assert len({draw(candidates, "12_0", s) for s in range(10)}) > 1
    assert len({draw(candidates, f"{i}_0", 0) for i in range(10)}) > 1
    assert draw([], "12_0", 0) is None


@pytest.fixture(scope="module")
def factory(source, graphs):
    return AgentFactory(source, graphs, AgentOptions(embedding="glove"))


@pytest.mark.slow
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_a_kidnapped_episode_has_one_jump_at_step_k(factory, val_seen, graphs, scenario):
    episodes = val_seen[:16]
    runs = [run_kidnapped(factory.make("heuristic+recovery"), episodes, graphs, scenario, seed=1, max_steps=10,
                          progress=False) for _ in range(2)]
    assert runs[0] == runs[1]  # the same seed, the same kidnaps
    by_id = {ep.instr_id: ep for ep in episodes}
    kidnapped = [t for t in runs[0] if "kidnap" in t]
    assert kidnapped or scenario == "close"
    for t in kidnapped:
        graph = graphs[by_id[t["instr_id"]].scan]
        nodes = [graph.node(v) for v, _, _ in t["trajectory"]]
        jumps = [i for i, (a, b) in enumerate(zip(nodes, nodes[1:])) if a != b and b not in graph.adjacent[a]]
        k = t["kidnap"]
        assert k["scenario"] == scenario and k["seed"] == 1 and k["step"] == kidnap_step(by_id[t["instr_id"]])
        # Exactly the relocation leaves the graph's edges (a Visited destination may be a neighbour: no jump then).
        expected = [] if graph.navigable[graph.node(k["from"]), graph.node(k["to"])] else [(k["from"], k["to"])]
        assert [(graph.ids[nodes[i]], graph.ids[nodes[i + 1]]) for i in jumps] == expected
    evaluate(runs[0], episodes, graphs, allow_jumps=True)  # a valid leaderboard file with jumps


def test_every_agent_goes_on_after_a_kidnap_on_a_disconnected_map(val_seen, graphs, glove_obs):
    """The neural planner's map and the recovery memory are cut in two by the jump; neither may fail."""
    import torch

    from conftest import tiny_policy
    from stratxplore.agents.policy import PolicyAgent
    from stratxplore.agents.recovery_agent import RecoveryAgent
    from stratxplore.recovery import RecoveryConfig

    episodes = val_seen[:12]
    policy = tiny_policy(glove_obs.views, graphs)
    torch.manual_seed(0)
    for agent in (PolicyAgent(policy), RecoveryAgent(policy, NoObjects(), RecoveryConfig(confidence_threshold=1.0))):
        trajectories = run_kidnapped(agent, episodes, graphs, "3-hop", seed=0, max_steps=8, progress=False)
        assert any("kidnap" in t for t in trajectories)
        longer = [t for t in trajectories if "kidnap" in t and len(t["trajectory"]) > t["kidnap"]["step"] + 2]
        assert longer, "no agent moved after its kidnap"


def test_the_wrapped_agent_reports_a_relocation_at_its_first_step_after_the_kidnap_and_never_otherwise(
        val_seen, graphs, glove_obs):
    """With a switch that never fires before a relocation and, after one, always fires and stops, a kidnapped
    episode ends where it lands; an episode that was not kidnapped runs as with no relocated settings at all (its
    moves, a planner's jumps to far frontiers included, always end where they aimed)."""
    import torch

    from conftest import tiny_policy
    from stratxplore.agents.recovery_agent import RecoveryAgent
    from stratxplore.recovery import RecoveryConfig, RelocationConfig

    episodes, policy = val_seen[:12], tiny_policy(glove_obs.views, graphs)
    never = RecoveryConfig(confidence_threshold=0.0)
    stops = RelocationConfig(threshold=1.0, stop_threshold=0.0)
    for scenario in ("visited", "3-hop"):
        torch.manual_seed(0)
        plain = run_kidnapped(RecoveryAgent(policy, NoObjects(), never), episodes, graphs, scenario, seed=0,
                              max_steps=8, progress=False)
        torch.manual_seed(0)
        moved = run_kidnapped(RecoveryAgent(policy, NoObjects(), never, relocation=stops), episodes, graphs,
                              scenario, seed=0, max_steps=8, progress=False)
        kidnapped = [t for t in moved if "kidnap" in t]
        assert kidnapped and len(kidnapped) < len(moved)
        for before, after in zip(plain, moved):
            if "kidnap" in after:
                assert after["trajectory"][-1][0] == after["kidnap"]["to"]
                assert after["trajectory"] == before["trajectory"][:len(after["trajectory"])]
            else:
                assert after == before
        assert any(len(a["trajectory"]) < len(b["trajectory"]) for a, b in zip(moved, plain)), "none went on"
        assert run_agent(RecoveryAgent(policy, NoObjects(), never, relocation=stops), episodes, graphs, max_steps=8,
                         progress=False) == run_agent(RecoveryAgent(policy, NoObjects(), never), episodes, graphs,
                                                      max_steps=8, progress=False)


def test_with_return_steps_a_kidnapped_agent_walks_back_to_where_it_was_and_others_run_as_without(
        val_seen, graphs, glove_obs):
    """``RelocationConfig.return_steps``: after a Visited kidnap (the agent lands on a node it stood on, so its map
    holds a route back) its next action walks that route to where the kidnap took it from, unless it stops where it
    lands; an episode that was not kidnapped, and a run without kidnaps, are as without the option."""
    import torch

    from conftest import tiny_policy
    from stratxplore.agents.recovery_agent import RecoveryAgent
    from stratxplore.recovery import RecoveryConfig, RelocationConfig

    episodes, policy = val_seen[:12], tiny_policy(glove_obs.views, graphs)
    plain_config, back = RecoveryConfig(confidence_threshold=0.0), RelocationConfig(return_steps=2)
    torch.manual_seed(0)
    plain = run_kidnapped(RecoveryAgent(policy, NoObjects(), plain_config), episodes, graphs, "visited", seed=0,
                          max_steps=8, progress=False)
    torch.manual_seed(0)
    walked_back = run_kidnapped(RecoveryAgent(policy, NoObjects(), plain_config, relocation=back), episodes, graphs,
                                "visited", seed=0, max_steps=8, progress=False)
    returned = 0
    for before, after in zip(plain, walked_back):
        if "kidnap" not in after:
            assert after == before
            continue
        k, walked = after["kidnap"], [v for v, _, _ in after["trajectory"]]
        graph = graphs[next(e.scan for e in episodes if e.instr_id == after["instr_id"])]
        leg = jump_leg([graph.node(v) for v in walked], graph, k)
        rest = walked[leg + 1:]
        if len(rest) > 1:  # it did not stop where it landed: the known route back, then on from there
            home = rest.index(k["from"])
            assert all(graph.node(b) in graph.adjacent[graph.node(a)] for a, b in zip(rest, rest[1:home + 1]))
            assert set(rest[1:home]) <= set(walked[:leg + 1])  # through nodes it had stood on
            returned += 1
    assert returned, "no kidnapped episode walked back"
    assert run_agent(RecoveryAgent(policy, NoObjects(), plain_config, relocation=back), episodes, graphs, max_steps=8,
                     progress=False) == run_agent(RecoveryAgent(policy, NoObjects(), plain_config), episodes,
                                                  graphs, max_steps=8, progress=False)


@pytest.mark.slow
def test_the_forked_study_gives_what_each_run_on_its_own_gives(factory, val_seen, graphs, glove_obs):
    """``kidnap_runs`` takes the steps before the kidnap once and shares continuations to the same node: every
    trajectory (and recovery log) must be what a separate kidnapped run of the whole episode gives, for agents with
    each kind of memory (landmark progress; recovery's memories; the planner's topological map)."""
    from conftest import tiny_policy
    from stratxplore.agents.policy import PolicyAgent
    from stratxplore.agents.recovery_agent import RecoveryAgent
    from stratxplore.recovery import RecoveryConfig

    episodes, runs = val_seen[:12], [(s, seed) for s in SCENARIOS for seed in (0, 1)]
    policy = tiny_policy(glove_obs.views, graphs)
    agents = [factory.make("heuristic+recovery"), PolicyAgent(policy),
              RecoveryAgent(policy, glove_obs, RecoveryConfig(confidence_threshold=0.6))]
    for agent in agents:
        plain, forked = kidnap_runs(agent, episodes, graphs, runs, max_steps=8, progress=False)
        assert plain == run_agent(agent, episodes, graphs, max_steps=8, progress=False)
        for scenario, seed in runs:
            assert forked[scenario, seed] == run_kidnapped(agent, episodes, graphs, scenario, seed, max_steps=8,
                                                           progress=False), (agent.name, scenario, seed)
    assert any(t.get("recovery") for t in forked["3-hop", 0]), "the switch never fired: the logs were not tested"


def test_a_saved_episode_resumes_as_if_it_had_never_stopped(factory, val_seen, graphs):
    from stratxplore.agents import RandomWalkAgent, RandomWalkConfig
    from stratxplore.agents.base import save_episode
    from stratxplore.eval.runner import resume_agent, snapshot

    agent, episodes, saved = factory.make("heuristic+recovery"), val_seen[:6], {}

    def pause(env, obs):
        for i, o in enumerate(obs):
            if not o.done and o.step == 2 and o.instr_id not in saved:
                saved[o.instr_id] = snapshot(env, agent, i, o)
        return obs

    whole = run_agent(agent, episodes, graphs, max_steps=8, progress=False, intervene=pause)
    assert len(saved) == len(episodes)
    for _ in range(2):  # a saved state is copied when resumed: it can be resumed again
        assert resume_agent(agent, list(saved.values()), graphs, max_steps=8, progress=False) == whole
    with pytest.raises(ValueError, match="appears twice"):
        resume_agent(agent, [saved[episodes[0].instr_id]] * 2, graphs, progress=False)
    with pytest.raises(TypeError, match="cannot be saved"):
        save_episode(RandomWalkAgent(RandomWalkConfig()), episodes[0].instr_id)


def test_the_study_on_a_few_real_episodes(factory, val_seen, graphs):
    agents = {"heuristic": lambda: factory.make("heuristic"), "heuristic+recovery":
              lambda: factory.make("heuristic+recovery")}
    saved = []
    results = kidnap_study(agents, val_seen[:10], graphs, ["visited", "guiding"], seeds=(0, 1), max_steps=8,
                           progress=False, save=lambda *a: saved.append(a))
    assert len(saved) == 2 * 2 * 2
    # The wrapped agent's explorations travel with its kidnapped trajectories (for `show` and the report).
    for agent, _, _, trajectories in saved:
        assert all(("recovery" in t) == (agent == "heuristic+recovery") for t in trajectories)
    for r in results.values():
        assert set(r["scenarios"]) == {"visited", "guiding"}
        for row in r["scenarios"].values():
            assert len(row["runs"]) == 2 and row["d_sr"]["min"] <= row["d_sr"]["mean"] <= row["d_sr"]["max"]
    baseline = results["heuristic"]["baseline"]
    assert baseline["kidnapped"] == 0 and baseline["spl_without_jump"] == pytest.approx(baseline["spl"], abs=0.01)
    assert all(isinstance(r["seconds"], float) and r["seconds"] >= 0 for r in results.values())
    for row in results["heuristic"]["scenarios"].values():  # the outcomes of a run add up
        for run in row["runs"]:
            o = run["outcomes"]
            assert o["kidnapped"] == run["kidnapped"]
            assert o["lost"] == o["landed_in_reach"] + o["reached_later"] + o["never_in_reach"]
    table = kidnap_markdown(results, "val_seen", (0, 1))
    assert "StratXplore (paper)" in table and "| heuristic+recovery |" in table
    assert "Wall time of each agent's study (2 seeds, baseline included): heuristic " in table
    assert "| heuristic | guiding | " in table.split("What the kidnap changed")[1]


def test_spl_without_the_jump_leaves_out_only_the_jump(ladder):
    graphs = {"toy": ladder}
    ep = Episode("toy_0", "toy", 0, ("v0", "v1", "v2", "v3", "v4"), 0.0, "walk")
    t = {"instr_id": "toy_0", "trajectory": [["v0", 0, 0], ["v1", 0, 0], ["v9", 0, 0], ["v4", 0, 0]],
         "kidnap": {"step": 1, "from": "v1", "to": "v9", "scenario": "3-hop", "seed": 0}}
    m = kidnap_metrics([t], [ep], graphs)
    jump = ladder.distance("v1", "v9")
    walked = 1 + jump + ladder.distance("v9", "v4")
    assert m["sr"] == 100 and m["spl"] == pytest.approx(100 * 4 / walked)
    assert m["spl_without_jump"] == pytest.approx(100 * 4 / max(walked - jump, 4))


def test_what_a_kidnap_changed_is_sorted_by_what_happened_after_the_jump(ladder):
    """On the ladder with the goal v4: each episode solved without a kidnap and failed with one falls in one cause,
    and an episode the kidnap turned into a success counts as gained."""
    graphs = {"toy": ladder}
    eps = [Episode(f"toy_{i}", "toy", i, ("v0", "v1", "v2", "v3", "v4"), 0.0, "walk") for i in range(5)]

    def walk(*nodes):
        return [[v, 0.0, 0.0] for v in nodes]

    def jumped(i, nodes, frm, to):
        return {"instr_id": f"toy_{i}", "trajectory": walk(*nodes),
                "kidnap": {"step": 1, "from": frm, "to": to, "scenario": "close", "seed": 0}}

    solved = walk("v0", "v1", "v2", "v3", "v4")
    plain = [{"instr_id": f"toy_{i}", "trajectory": solved} for i in range(4)]
    plain.append({"instr_id": "toy_4", "trajectory": walk("v0", "v5")})  # failed without a kidnap
    kidnapped = [
        jumped(0, ["v0", "v1", "v9", "v8", "v7"], "v1", "v9"),  # v9 is 2.5 m from v4: landed in reach, walked away
        jumped(1, ["v0", "v1", "v6", "v7", "v8", "v9", "v8", "v7"], "v1", "v6"),  # reached v9 later, ended at v7
        jumped(2, ["v0", "v1", "v6", "v5"], "v1", "v6"),  # never within 3 m of v4 after the jump
        jumped(3, ["v0", "v1", "v6", "v7", "v8", "v9", "v4"], "v1", "v6"),  # kidnapped, still solved
        jumped(4, ["v0", "v5", "v9", "v4"], "v5", "v9"),  # failed without, solved with
    ]
    assert ladder.distance("v9", "v4") < 3.0 <= ladder.distance("v8", "v4")
    out = kidnap_outcomes(plain, kidnapped, eps, graphs)
    assert out == {"kidnapped": 5, "lost": 3, "gained": 1, "landed_in_reach": 1, "reached_later": 1,
                   "never_in_reach": 1, "explored": 0, "explored_without": 0}
    # An episode left as it was (stopped before step k) counts nowhere.
    kidnapped[2] = {"instr_id": "toy_2", "trajectory": solved}
    assert kidnap_outcomes(plain, kidnapped, eps, graphs)["lost"] == 2


def test_explorations_are_counted_from_the_kidnap_step_with_and_without_the_kidnap(ladder):
    """An exploration before the kidnap's step does not count; one at it does (the first decision where the agent
    lands); the run without the kidnap is read over the same episodes from the same step."""
    graphs = {"toy": ladder}
    eps = [Episode(f"toy_{i}", "toy", i, ("v0", "v1", "v2", "v3", "v4"), 0.0, "walk") for i in range(3)]
    solved = [[v, 0.0, 0.0] for v in ("v0", "v1", "v2", "v3", "v4")]

    def explorations(*steps):
        return [{"step": s, "target": "v5", "route": ["v5"], "frontiers": []} for s in steps]

    plain = [{"instr_id": "toy_0", "trajectory": solved, "recovery": explorations(3)},
             {"instr_id": "toy_1", "trajectory": solved, "recovery": explorations(0)},
             {"instr_id": "toy_2", "trajectory": solved, "recovery": []}]
    jump = {"step": 2, "from": "v2", "to": "v9", "scenario": "close", "seed": 0}
    kidnapped = [{"instr_id": f"toy_{i}", "trajectory": solved[:3] + [["v9", 0.0, 0.0], ["v4", 0.0, 0.0]],
                  "kidnap": jump, "recovery": r} for i, r in enumerate([explorations(2), explorations(1), []])]
    out = kidnap_outcomes(plain, kidnapped, eps, graphs)
    assert (out["kidnapped"], out["explored"], out["explored_without"]) == (3, 1, 1)
    # A trajectory of an agent without the module has no log: nothing explored.
    assert kidnap_outcomes([{k: v for k, v in t.items() if k != "recovery"} for t in plain],
                           [{k: v for k, v in t.items() if k != "recovery"} for t in kidnapped],
                           eps, graphs)["explored"] == 0


def test_a_close_sweep_writes_its_table_its_target_and_its_choice(tmp_path):
    from stratxplore.experiments.kidnap import write_close_sweep

    def entry(sr, d):
        return {"baseline": {"sr": sr, "spl": sr - 5, "episodes": 100},
                "scenarios": {"close": {"d_sr": {"mean": d, "min": d - 1, "max": d + 1}, "d_spl": {"mean": d}}}}

    rows = [("planner", entry(40.0, -6.0)), ("switch a", entry(41.0, -3.0)), ("switch b", entry(41.0, -5.0))]
    text = write_close_sweep(tmp_path / "sweep", "A sweep", rows, 1, ["a"])
    assert text == (tmp_path / "sweep.md").read_text()
    assert "(seeds 0, 1, 2; 100 episodes)" in text and "is -4.00 SR here" in text  # two thirds of -6
    assert "| switch a | 41.00 | 36.00 | -3.00 (-4.0..-2.0) | -3.00 | 50% | 38.00 |" in text
    assert text.rstrip().endswith("Chosen (the smallest loss): switch a, saved beside the checkpoint.")
    saved = json.loads((tmp_path / "sweep.json").read_text())
    assert saved["chosen"] == ["a"] and list(saved["val_seen"]) == ["planner", "switch a", "switch b"]


CHECKPOINT = "results/checkpoints/default.weights.pt"


@pytest.mark.slow
def test_the_relocation_study_chooses_how_far_on_close_then_where_on_every_kidnap(tmp_path, capsys):
    from pathlib import Path

    from stratxplore.cli.main import main
    from stratxplore.data.io import settings_path
    from stratxplore.experiments.relocation_study import mean_change

    root = Path(__file__).resolve().parents[1]
    saved = settings_path(root / CHECKPOINT).read_bytes()
    # The committed checkpoint trained on the held-out houses: it chooses on val_seen.
    assert main(["study", "relocation", "--checkpoint", str(root / CHECKPOINT), "--selection", "val_seen",
                 "--episodes", "12", "--seeds", "0", "--return-steps", "2", "0", "1", "--return-thresholds", "1",
                 "0.5", "--out", str(tmp_path), "--quiet"]) == 0
    result = json.loads((tmp_path / "result.json").read_text())
    close = result["close"]
    assert [r["return_steps"] for r in close] == [0, 1, 2]  # the order equals are broken in: fewer moves first
    assert all(list(r["scenarios"]) == ["close"] for r in close) and list(result["planner"]["scenarios"]) == [
        *SCENARIOS]
    # Without a kidnap a relocation setting changes nothing: every row has one baseline.
    assert len({json.dumps(r["baseline"], sort_keys=True) for r in close + result["gates"]}) == 1
    best = max(r["scenarios"]["close"]["d_sr"]["mean"] for r in close)
    n = result["chosen"]["relocated_return_steps"]
    assert n == next(r["return_steps"] for r in close if r["scenarios"]["close"]["d_sr"]["mean"] == best)
    gates = result["gates"]
    assert [r["return_threshold"] for r in gates] == ([0.5, 1.0] if n else [])
    gate = result["chosen"]["relocated_return_threshold"]
    assert gate == (next(r["return_threshold"] for r in gates if mean_change(r) == max(map(mean_change, gates)))
                    if n else 1.0)
    table = (tmp_path / "table.md").read_text()
    assert "chosen on val_seen kidnaps (12 episodes, seeds 0" in table and "| neural (the planner alone) |" in table
    assert settings_path(root / CHECKPOINT).read_bytes() == saved  # a sample chooses nothing to save
    with pytest.raises(SystemExit) as exit_:
        main(["study", "relocation", "--checkpoint", CHECKPOINT, "--switch", "relocated_return_steps=1"])
    assert exit_.value.code == 2
    assert "relocated_return_steps is what this study chooses" in capsys.readouterr().err


def test_a_relocation_choice_is_saved_beside_the_switch_which_stays_as_chosen(tmp_path):
    from stratxplore.agents.recovery_agent import load_recovery_settings, save_recovery_settings
    from stratxplore.data.io import read_provenance
    from stratxplore.experiments.relocation_study import save_relocation
    from stratxplore.recovery import RecoveryConfig

    checkpoint = tmp_path / "planner.weights.pt"
    save_recovery_settings(checkpoint, RecoveryConfig(confidence_threshold=0.1, switch_candidates="unvisited"),
                           chosen_on="heldout", by="SR")
    save_relocation(checkpoint, {"relocated_return_steps": 2, "relocated_return_threshold": 0.7},
                    "heldout kidnaps, seeds 0, 1, 2 (study relocation)", "Close, then all four")
    settings = load_recovery_settings(checkpoint)
    assert settings["confidence_threshold"] == 0.1 and settings["switch_candidates"] == "unvisited"
    assert settings["relocated_return_steps"] == 2 and settings["relocated_return_threshold"] == 0.7
    assert settings["relocated_threshold"] is None  # what was not chosen keeps its saved value
    assert read_provenance(checkpoint, "recovery") == {
        "chosen_on": "heldout", "by": "SR", "relocated_chosen_on": "heldout kidnaps, seeds 0, 1, 2 (study relocation)",
        "relocated_by": "Close, then all four"}
    # A later calibration saves its switch with the settings after a relocation, and how they were chosen.
    from stratxplore.agents.recovery_agent import relocation_provenance, split_settings

    save_recovery_settings(checkpoint, RecoveryConfig(confidence_threshold=0.2),
                           split_settings(load_recovery_settings(checkpoint))[1], chosen_on="heldout", by="SPL",
                           **relocation_provenance(checkpoint))
    assert load_recovery_settings(checkpoint)["relocated_return_steps"] == 2
    assert read_provenance(checkpoint, "recovery")["relocated_by"] == "Close, then all four"
