"""The neural planner and its training, on tiny configs and real episodes."""

import json
import random
from dataclasses import replace

import numpy as np
import pytest
import torch

from conftest import TINY, tiny_policy
from stratxplore.agents.policy import PolicyAgent
from stratxplore.cli import main
from stratxplore.data.errors import DataError
from stratxplore.env.batch import BatchEnv
from stratxplore.eval.evaluate import evaluate
from stratxplore.eval.runner import run_agent
from stratxplore.train.checkpoint import load_checkpoint
from stratxplore.train.config import dump_config, from_dict, load_config, replaced, to_dict
from stratxplore.train.imitation import imitation_loss, sampled
from stratxplore.train.teacher import teacher_targets
from stratxplore.train.trainer import Trainer, make_optimizer


@pytest.mark.parametrize("revisit", [True, False])
def test_output_shapes_and_masks(glove_obs, graphs, val_seen, revisit):
    policy = tiny_policy(glove_obs.views, graphs, revisit=revisit)
    env = BatchEnv(graphs)
    obs = env.reset(val_seen[:3])
    policy.reset(obs)
    policy.inputs(obs)  # step 0
    obs = env.step([o.candidates[0].viewpoint_id for o in obs])
    batch = policy.inputs(obs)
    out = policy.model(batch, pretraining=True)
    b, n = batch["node_mask"].shape
    c = batch["cand_mask"].shape[1]
    assert out["logits"].shape == (b, n) and out["confidence"].shape == (b, c) and out["deviation"].shape == (b, n, 3)
    assert out["local_logits"].shape == (b, 1 + c) and out["fusion"].shape == (b, 1)
    # Stop and frontiers are allowed, and visited nodes other than the current one with ``revisit``; padding never.
    for i, o in enumerate(obs):
        m = policy.maps[o.instr_id]
        for v, k in m.index.items():
            allowed = v not in m.visited_at or (revisit and v != o.viewpoint)
            assert torch.isfinite(out["logits"][i, k + 1]) == allowed
            assert torch.isfinite(out["global_logits"][i, k + 1]) == allowed  # each branch masked as the mix
        assert torch.isinf(out["logits"][i, len(m.nodes) + 1:]).all() and torch.isfinite(out["logits"][i, 0])
        conf = out["confidence"][i, :len(o.candidates)]
        assert ((conf > 0) & (conf < 1)).all()
    # Node distances in the agent's graph: symmetric, zero on the diagonal.
    n0 = len(policy.maps[obs[0].instr_id].nodes)
    d = batch["node_dist"][0, 1:n0 + 1, 1:n0 + 1]
    assert torch.allclose(d, d.T) and not d.diagonal().any()


def test_bev_local_branch_shapes(glove_obs, graphs, val_seen, source):
    from stratxplore.features.scene import BEVContext, SceneObjects

    policy = tiny_policy(glove_obs.views, graphs, local_branch="bev")
    policy.context = BEVContext(SceneObjects(source, graphs), glove_obs.embedder)
    env = BatchEnv(graphs)
    obs = env.reset(val_seen[:2])
    policy.reset(obs)
    batch = policy.inputs(obs)
    assert batch["local_feats"].shape[1] == 1 + batch["cand_mask"].shape[1] + 441
    assert batch["local_kind"][0, -1] == 2 and batch["local_angle"][0, -1, 3] == 1
    assert policy.model(batch)["logits"].shape[0] == 2


def test_teacher_reaches_the_goal_from_any_node(glove_obs, graphs, val_seen):
    policy = tiny_policy(glove_obs.views, graphs)
    rng = random.Random(0)
    env = BatchEnv(graphs)
    for ep in rng.sample(val_seen, 12):
        g = graphs[ep.scan]
        start = rng.choice(g.ids)
        ep = replace(ep, path=(start,) + ep.path[1:] if len(ep.path) > 1 else (start, ep.goal))
        obs = env.reset([ep])
        policy.reset(obs)
        for _ in range(60):
            batch = policy.inputs(obs)
            k = int(teacher_targets(policy, obs, batch, graphs)[0])
            if k == 0:
                break
            m = policy.maps[ep.instr_id]
            obs = env.step([m.route(obs[0].viewpoint, m.nodes[k - 1])])
        assert obs[0].viewpoint == ep.goal
        walked = [t[0] for t in env.trajectories()[0]["trajectory"]]
        assert len(walked) - 1 <= 3 * len(g.path(start, ep.goal)) + 5


@pytest.mark.slow
def test_the_model_overfits_16_real_episodes(glove_obs, graphs, val_seen):
    policy = tiny_policy(glove_obs.views, graphs, hidden=64)
    sample = val_seen[:16]
    opt = torch.optim.Adam([p for p in policy.model.parameters() if p.requires_grad], lr=3e-3)
    for _ in range(150):
        policy.model.train()
        loss, stats = imitation_loss(policy, sample, graphs, replaced(TINY, max_steps=10, recipe="teacher_forced"),
                                     0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        if stats["accuracy"] == 1.0 and stats["ce"] < 0.05:
            break
    report = evaluate(run_agent(PolicyAgent(policy), sample, graphs, max_steps=10, progress=False), sample, graphs)
    assert report.summary["sr"] == 100


def test_config_yaml_round_trip_and_mismatch(tmp_path):
    assert load_config_text(dump_config(TINY), tmp_path) == TINY
    with pytest.raises(DataError, match="not a training configuration"):
        from_dict({"nonsense": 1})
    with pytest.raises(ValueError, match="gives 51-d view features"):
        from_dict({**to_dict(TINY), "model": {**to_dict(TINY)["model"], "feature_dim": 385}})


def load_config_text(text, tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return load_config(path)


def small_trainer(out, glove_obs, source, resume=False, **overrides):
    config = replaced(TINY, **overrides)
    return Trainer(config, out, source, resume=resume, progress=False, observations=glove_obs)


@pytest.mark.slow
def test_kill_and_resume_continues_to_the_same_weights(tmp_path, glove_obs, source):
    straight = small_trainer(tmp_path / "a", glove_obs, source)
    straight.train(max_batches=4)
    first = small_trainer(tmp_path / "b", glove_obs, source)
    first.train(max_batches=2)  # checkpoint_every = 2: last.pt holds batch 2; then the process "dies"
    del first
    resumed = small_trainer(tmp_path / "b", glove_obs, source, resume=True)
    assert resumed.state["step"] == 2
    resumed.train(max_batches=2)
    for (k, a), b in zip(straight.model.state_dict().items(), resumed.model.state_dict().values()):
        assert torch.equal(a, b), k
    with pytest.raises(DataError, match="another configuration: optim.lr"):
        small_trainer(tmp_path / "b", glove_obs, source, resume=True, lr=0.5)
    state = load_checkpoint(tmp_path / "b" / "last.pt")
    assert state["progress"]["step"] == 4 and (tmp_path / "b" / "last.yaml").is_file()


def test_a_truncated_checkpoint_is_a_clear_error(tmp_path):
    bad = tmp_path / "last.pt"
    bad.write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(DataError, match="last.pt: not a readable checkpoint"):
        load_checkpoint(bad)


def test_cached_text_is_the_same_in_any_batch():
    from stratxplore.model.text_encoder import TextEncoder

    torch.manual_seed(0)
    enc = TextEncoder(replace(TINY.model, freeze_text=True)).eval()
    long_ids = torch.tensor([[101, 5, 6, 7, 8, 102], [101, 9, 102, 0, 0, 0]])
    mask = long_ids != 0
    first = enc(long_ids, mask)
    # The second again, now in a batch padded to 3 tokens, and the first in one padded to 8.
    again = enc(long_ids[1:, :3], mask[1:, :3])
    assert torch.allclose(again[0], first[1, :3])
    wide = torch.zeros(1, 8, dtype=torch.long)
    wide[0, :6] = long_ids[0]
    assert torch.allclose(enc(wide, wide != 0)[0, :6], first[0])
    assert len(enc._cache) == 2


def test_adapted_text_cached_at_inference_is_what_the_weights_compute_and_follows_their_changes():
    from stratxplore.model.text_encoder import TextEncoder

    torch.manual_seed(0)
    enc = TextEncoder(replace(TINY.model, freeze_text=True, text_adapter_layers=1)).eval()
    with torch.no_grad():  # trained output maps (a fresh adapter is the identity, which would hide a stale cache)
        for out_map in (enc.adapter[0].self_attn.out_proj, enc.adapter[0].ffn[2]):
            out_map.weight.normal_()
    ids = torch.tensor([[101, 5, 6, 7, 8, 102], [101, 9, 102, 0, 0, 0]])
    mask = ids != 0
    fresh = enc(ids, mask)  # gradients on: computed, not cached
    with torch.no_grad():
        cached = enc(ids, mask)
        assert len(enc._adapted) == 2
        assert torch.allclose(cached[mask], fresh[mask], atol=1e-6) and not cached[~mask].any()
        assert torch.allclose(enc(ids[1:, :3], mask[1:, :3])[0], fresh[1, :3], atol=1e-6)  # another padding
    # An optimiser step changes the weights in place: the next inference must not read the old outputs.
    optimiser = torch.optim.SGD(enc.adapter.parameters(), lr=0.1)
    enc.train()
    enc(ids, mask)[mask].sum().backward()
    optimiser.step()
    enc.eval()
    with torch.no_grad():
        after = enc(ids, mask)
    assert torch.allclose(after[mask], enc(ids, mask)[mask], atol=1e-6)
    assert not torch.allclose(after[mask], cached[mask], atol=1e-3)


def test_the_known_graph_distances_and_routes_are_those_of_its_edges():
    import networkx as nx

    from stratxplore.agents.neural_state import TopoMap

    rng = np.random.default_rng(0)
    m = TopoMap()
    m.nodes = [f"n{i}" for i in range(12)]
    m.index = {v: i for i, v in enumerate(m.nodes)}
    g = nx.Graph()
    for i in range(1, 12):  # a random tree, then a few chords
        for j in {int(rng.integers(0, i)), int(rng.integers(0, 12))} - {i}:
            if (i, j) not in m._edge_set:
                d = float(rng.uniform(0.5, 3.0))
                m._edge_set |= {(i, j), (j, i)}
                m.edges.append((i, j, d))
                g.add_edge(i, j, weight=d)
    for source in range(12):
        _, from_source, _ = m.shortest(source)
        expected = nx.single_source_dijkstra_path_length(g, source)
        np.testing.assert_allclose(from_source, [expected[k] for k in range(12)])
        hops = nx.single_source_shortest_path_length(g, source)
        assert m.hops(source).tolist() == [hops[k] for k in range(12)]
        route = m.route(m.nodes[source], "n11")
        length = sum(g[a][b]["weight"] for a, b in zip([source] + [m.index[v] for v in route[:-1]],
                                                         [m.index[v] for v in route]))
        assert length == pytest.approx(expected[11])
    # A second component, as a kidnapping leaves it (the caches cleared as `update` clears them): unreachable both ways.
    m.nodes += ["n12", "n13"]
    m.index.update({"n12": 12, "n13": 13})
    m.edges.append((12, 13, 1.0))
    m._edge_set |= {(12, 13), (13, 12)}
    m._paths = m._hops = m._csr = None
    assert np.isinf(m.hops(0)[12:]).all() and m.hops(13).tolist() == [np.inf] * 12 + [1.0, 0.0]


@pytest.mark.slow
def test_last_checkpoint_knows_the_best_score(tmp_path, glove_obs, source):
    # A run resumed after an epoch boundary must not take a worse epoch for the best one: the score of the best
    # epoch has to be in last.pt (it used to be saved only after last.pt was written).
    trainer = small_trainer(tmp_path / "run", glove_obs, source)
    trainer.train()
    history = trainer.state["history"][-1]
    best = history["heldout_sr"] + history["heldout_spl"]  # chosen on the selection split
    assert load_checkpoint(tmp_path / "run" / "last.pt")["progress"]["best"] == best
    assert load_checkpoint(tmp_path / "run" / "best.pt")["progress"]["best"] == best


@pytest.mark.slow
def test_the_best_epoch_is_chosen_on_the_same_episodes_every_epoch(tmp_path, glove_obs, source):
    # After the last epoch the whole splits are validated; the best checkpoint must still be chosen on the subset
    # every earlier epoch was scored on (it used to compare the whole split's score with the subsets').
    trainer = small_trainer(tmp_path / "run", glove_obs, source, epochs=2, val_episodes=3, val_full_at_end=True,
                            val_splits=("val_seen",))
    trainer.train()
    first, last = trainer.state["history"]
    assert "val_seen_subset_sr" not in first and "val_seen_subset_sr" in last
    written = json.loads((tmp_path / "run" / "val_history.json").read_text())
    assert [h["epoch"] for h in written] == [0, 1]  # the last epoch's entry used to lack its number
    full = written[-1]
    assert full["val_seen_sr"] == last["val_seen_sr"]  # the whole split's, reported
    scores = [h.get("val_seen_subset_sr", h["val_seen_sr"]) + h.get("val_seen_subset_spl", h["val_seen_spl"])
              for h in (first, last)]
    assert trainer.state["best"] == max(scores)


def test_object_token_local_branch(glove_obs, graphs, val_seen):
    """One token per visible object: its name embedding and box area, at its box centre's direction."""
    import math

    import numpy as np

    from stratxplore.features.object_tokens import ObjectTokens, object_tokens

    tokens = ObjectTokens(glove_obs.objects, graphs, glove_obs.vocab.rows, glove_obs.vocab.vectors)
    ep = next(e for e in val_seen if sum(len(o.views) > 0 for o in glove_obs.objects[(e.scan, e.start)]) >= 3)
    node = graphs[ep.scan].node(ep.start)
    objects = [o for o in glove_obs.objects[(ep.scan, ep.start)] if len(o.views)]
    feats, pos = tokens(ep.scan, node, 0.0)
    assert len(feats) == min(len(objects), 32) and feats.shape[1] == glove_obs.dim + 1 and pos.shape == (len(feats), 4)
    areas = feats[:, -1]
    assert np.all(np.diff(areas) <= 0) and areas.max() <= 1  # largest first, a share of the image
    # Turning the agent turns every token by the same angle; elevation stays the world's.
    _, turned = tokens(ep.scan, node, math.pi / 2)
    np.testing.assert_allclose(np.arctan2(turned[:, 1], turned[:, 0]) % (2 * math.pi),
                               (np.arctan2(pos[:, 1], pos[:, 0]) - math.pi / 2) % (2 * math.pi), atol=1e-5)
    np.testing.assert_allclose(turned[:, 2:], pos[:, 2:], atol=1e-6)
    # A box centred in its view points along the view's centre.
    from stratxplore.data.objects import AnnotatedObject

    centred = AnnotatedObject("1", objects[0].name, np.array([14]), np.array([[300.0, 220, 40, 40]]))
    _, direction = object_tokens([centred], glove_obs.vocab.rows, glove_obs.vocab.vectors)
    np.testing.assert_allclose(direction[0], [math.radians(60), 0.0], atol=1e-9)
    policy = tiny_policy(glove_obs.views, graphs, local_branch="objects")
    policy.context = tokens
    obs = BatchEnv(graphs).reset([ep, val_seen[1]])
    policy.reset(obs)
    batch = policy.inputs(obs)
    assert batch["local_feats"].shape[1] == 1 + batch["cand_mask"].shape[1] + max(
        len(tokens(o.scan, o.node, o.heading)[0]) for o in obs)
    assert policy.model(batch)["logits"].shape[0] == 2


@pytest.mark.slow
def test_training_on_r4r_reads_r4r_episodes(tmp_path, glove_obs, source):
    trainer = small_trainer(tmp_path / "run", glove_obs, source, dataset="r4r", train_episodes=4, val_episodes=2,
                            val_splits=("val_seen",))
    # R4R train is generated from R2R train: 9 instructions per joined path, ids of the generated paths.
    assert len(trainer.episodes) > 200_000 and all(len(ep.path) >= 5 for ep in trainer.episodes[:100])
    trainer.train()
    assert trainer.state["step"] == 1 and "val_seen_sr" in trainer.state["history"][0]
    with pytest.raises(ValueError, match="dataset must be one of"):
        replaced(TINY, dataset="rxr")


@pytest.mark.slow
def test_training_the_confidence_head_alone_leaves_the_planner_as_it_was(tmp_path, glove_obs, source, graphs,
                                                                         val_seen):
    """``trainable=confidence`` on ``on_policy`` rollouts: every weight but the head's is bit-equal afterwards, so
    the planner acts exactly as before; the head moved; the last epoch is the one kept."""
    trainer = small_trainer(tmp_path / "run", glove_obs, source, recipe="on_policy", trainable="confidence",
                            confidence_target="remaining", lr=0.01, warmup_steps=0, epochs=2,
                            val_splits=("val_seen",))
    before = {k: v.clone() for k, v in trainer.model.state_dict().items()}
    trainer.train()
    after = trainer.model.state_dict()
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert moved and all(k.startswith("confidence.") for k in moved)
    first, last = trainer.state["history"]
    assert first["val_seen_sr"] == last["val_seen_sr"] and first["val_seen_spl"] == last["val_seen_spl"]
    kept = torch.load(tmp_path / "run" / "best.weights.pt", weights_only=True)
    assert all(torch.equal(kept["model"][k], after[k]) for k in moved)


def test_the_greedy_rollout_acts_as_the_deployed_planner(glove_obs, graphs, val_seen, monkeypatch):
    """The on-policy rollout's greedy half goes where ``PolicyAgent`` goes, route moves to far frontiers included."""
    policy = tiny_policy(glove_obs.views, graphs)
    episodes = val_seen[:12]
    walked = []
    real_step = BatchEnv.step

    def spy(env, actions):
        walked.append(list(actions))
        return real_step(env, actions)

    policy.model.eval()
    with monkeypatch.context() as patch:
        patch.setattr(BatchEnv, "step", spy)
        sampled(policy, episodes, graphs, max_steps=6, variant="remaining", d_max=3.0, seed=0, greedy=True,
                head_only=True)
    trajectories = run_agent(PolicyAgent(policy), episodes, graphs, max_steps=6, progress=False)
    paths = {ep.instr_id: [ep.path[0]] for ep in episodes}
    for actions in walked:
        for ep, a in zip(episodes, actions):
            if a is not None:
                paths[ep.instr_id] += [a] if isinstance(a, str) else list(a)
    assert any(len(p) > 2 for p in paths.values())  # the policy did walk, not stop at once
    for t in trajectories:
        assert [p[0] for p in t["trajectory"]] == paths[t["instr_id"]]


def test_the_fused_optimizer_takes_adamws_steps():
    """The trainer's fused AdamW moves the weights as the per-tensor loop does (the arithmetic of AdamW with its
    decoupled weight decay), over several steps, so switching to it changed speed, not training."""
    config = replaced(TINY, lr=1e-2, weight_decay=0.1)
    torch.manual_seed(0)
    start = [torch.randn(5, 3), torch.randn(7)]
    ours = [w.clone().requires_grad_(True) for w in start]
    loop = [w.clone().requires_grad_(True) for w in start]
    fused = make_optimizer(ours, config)
    plain = torch.optim.AdamW(loop, lr=config.optim.lr, weight_decay=config.optim.weight_decay, foreach=False)
    assert fused.defaults["fused"]
    for _ in range(5):
        grads = [torch.randn_like(w) for w in start]
        for params, opt in ((ours, fused), (loop, plain)):
            for w, g in zip(params, grads):
                w.grad = g.clone()
            opt.step()
    for a, b, w in zip(ours, loop, start):
        assert not torch.equal(a, w)
        torch.testing.assert_close(a, b, rtol=1e-6, atol=1e-7)


def test_a_run_on_sighted_views_trains_and_runs_on_them(tmp_path, glove_obs, source, graphs, val_seen):
    """``view_objects=sighted``: the trainer's policy reads the views with the objects in sight, and the
    checkpoint's planner reads them again at inference; an unknown choice is refused."""
    from stratxplore.agents.neural import NeuralPolicy

    trainer = small_trainer(tmp_path / "run", glove_obs, source, view_objects="sighted", train_episodes=4,
                            val_episodes=2, val_splits=("val_seen",))
    ep = val_seen[0]
    sighted = trainer.policy.views(ep.scan, ep.start)
    assert sighted[:, -1].sum() > glove_obs.views(ep.scan, ep.start)[:, -1].sum()
    trainer.train()
    policy = NeuralPolicy.from_checkpoint(tmp_path / "run" / "best.weights.pt", source, graphs,
                                          observations=lambda name: glove_obs)
    assert np.array_equal(policy.views(ep.scan, ep.start), sighted)
    with pytest.raises(ValueError, match="view_objects must be one of"):
        replaced(TINY, view_objects="all")


def test_averaged_weights_are_the_mean_of_the_files_and_load_as_a_planner(tmp_path):
    from stratxplore.model import StratXplorePlanner
    from stratxplore.model.weights import load_planner
    from stratxplore.train.checkpoint import average_weights, save_weights

    paths = []
    for seed in (0, 1, 2):
        torch.manual_seed(seed)
        paths.append(save_weights(tmp_path / f"{seed}.weights.pt", TINY, StratXplorePlanner(TINY.model)))
    out = average_weights(paths, tmp_path / "soup.weights.pt")
    model, state = load_planner(out)
    assert main(["average", *map(str, paths), "--out", str(tmp_path / "cli.weights.pt")]) == 0
    by_cli = torch.load(tmp_path / "cli.weights.pt", weights_only=True)["model"]
    assert all(torch.equal(by_cli[k], v) for k, v in torch.load(out, weights_only=True)["model"].items())
    weights = [torch.load(p, weights_only=True)["model"] for p in paths]
    for name, tensor in model.state_dict().items():
        if name in weights[0] and tensor.is_floating_point():
            torch.testing.assert_close(tensor, (weights[0][name] + weights[1][name] + weights[2][name]) / 3)
    assert state["config"] == torch.load(paths[0], weights_only=True)["config"]
    assert state["metrics"]["averaged"] == [str(p) for p in paths]


def test_weights_of_other_inputs_or_shapes_are_not_averaged(tmp_path):
    from stratxplore.model import StratXplorePlanner
    from stratxplore.train.checkpoint import average_weights, save_weights

    base = save_weights(tmp_path / "a.weights.pt", TINY, StratXplorePlanner(TINY.model))
    sighted = save_weights(tmp_path / "b.weights.pt", replaced(TINY, view_objects="sighted"),
                           StratXplorePlanner(TINY.model))
    with pytest.raises(DataError, match="b.weights.pt.*'view_objects' differs"):
        average_weights([base, sighted], tmp_path / "soup.weights.pt")
    wider = replaced(TINY, model=replace(TINY.model, hidden=2 * TINY.model.hidden))
    with pytest.raises(DataError, match="'model' differs"):
        average_weights([base, save_weights(tmp_path / "c.weights.pt", wider, StratXplorePlanner(wider.model))],
                        tmp_path / "soup.weights.pt")
    assert not (tmp_path / "soup.weights.pt").exists()
    with pytest.raises(ValueError, match="at least two"):
        average_weights([base], tmp_path / "soup.weights.pt")
