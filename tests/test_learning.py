"""What imitation learning supervises and what the planner reads: the teacher, the sampled rollout, the batched
forward, the geometry inputs, the two confidence targets, the learning-rate schedule and DUET's end at the limit."""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import TINY, make_graph, tiny_policy
from stratxplore.agents.compass import opening_bias
from stratxplore.agents.mirror import mirror_rows, swap_left_right
from stratxplore.agents.neural import NeuralPolicy
from stratxplore.data.r2r import Episode
from stratxplore.env.batch import BatchEnv
from stratxplore.eval.runner import run_agent
from stratxplore.model import packing
from stratxplore.model.config import ModelConfig
from stratxplore.model.global_planner import GlobalPlanner
from stratxplore.model.layers import CrossModalLayer, TextLayer
from stratxplore.model.packing import (
    FastDropout,
    Instructions,
    Linear,
    Tokens,
    attend,
    distinct,
    grid_rows,
    map_distinct,
    on_grid_rows,
)
from stratxplore.recovery.targets import (
    confidence_targets,
    off_course,
    progress_targets,
    remaining_reference,
    remaining_targets,
)
from stratxplore.train import imitation, teacher
from stratxplore.train.config import replaced, with_overrides
from stratxplore.train.first_view_dropout import blind_starts, hide_first_views
from stratxplore.train.imitation import imitation_loss, sampled
from stratxplore.train.mirror import mirrored
from stratxplore.train.teacher import confidence_labels, teacher_targets
from stratxplore.train.trainer import lr_factor

ROOT = Path(__file__).resolve().parents[1]


def _set(config, *assignments):
    return with_overrides(config, list(assignments))


def test_the_teacher_walks_back_to_a_passed_goal_and_stops_there(glove_obs, graphs, val_seen):
    ep = next(e for e in val_seen if len(graphs[e.scan].adjacent[graphs[e.scan].node(e.goal)]) >= 2)
    g = graphs[ep.scan]
    beyond = next(g.ids[j] for j in sorted(g.adjacent[g.node(ep.goal)]) if g.ids[j] not in ep.path)
    policy = tiny_policy(glove_obs.views, graphs)
    env = BatchEnv(graphs)
    obs = env.reset([ep])
    policy.reset(obs)
    for v in [*ep.path[1:], beyond]:  # along the reference to the goal, then one step past it
        policy.inputs(obs)
        obs = env.step([v])
    batch = policy.inputs(obs)
    m = policy.maps[ep.instr_id]
    assert int(teacher_targets(policy, obs, batch, graphs)[0]) == m.index[ep.goal] + 1
    obs = env.step([m.route(beyond, ep.goal)])
    assert int(teacher_targets(policy, obs, policy.inputs(obs), graphs)[0]) == 0
    # Without revisiting the goal is not a choice: the teacher can only push on to a frontier.
    policy = tiny_policy(glove_obs.views, graphs, revisit=False)
    obs = env.reset([ep])
    policy.reset(obs)
    for v in [*ep.path[1:], beyond]:
        policy.inputs(obs)
        obs = env.step([v])
    target = int(teacher_targets(policy, obs, policy.inputs(obs), graphs)[0])
    assert target not in (0, policy.maps[ep.instr_id].index[ep.goal] + 1)


def test_sampled_rollouts_move_to_candidates_and_are_told_to_stop_at_the_goal(glove_obs, graphs, val_seen,
                                                                             monkeypatch):
    labels, moves = [], []
    real_targets, real_step = teacher.teacher_targets, BatchEnv.step

    def spy_targets(policy, observations, batch, graphs_, *walks):
        targets = real_targets(policy, observations, batch, graphs_, *walks)
        labels.extend((o.viewpoint == o.episode.goal, int(t)) for o, t in zip(observations, targets))
        return targets

    def spy_step(env, actions):
        before = env.observations()
        moves.extend((o, a) for o, a in zip(before, actions) if not o.done)
        return real_step(env, actions)

    monkeypatch.setattr(teacher, "teacher_targets", spy_targets)
    monkeypatch.setattr(BatchEnv, "step", spy_step)
    # Starts one step from the goal, so that samples of an untrained planner reach it in some episodes.
    short = [replace(e, path=e.path[-2:]) for e in val_seen[:24]]
    policy = tiny_policy(glove_obs.views, graphs)
    sampled(policy, short, graphs, max_steps=8, variant="progress", d_max=3.0, seed=0)
    at_goal = [t for here, t in labels if here]
    assert at_goal and all(t == 0 for t in at_goal)
    assert all(t != 0 for here, t in labels if not here)
    # Every sampled action is stopping or one of the current candidates, never a far frontier.
    assert moves and all(a is None or a in {c.viewpoint_id for c in o.candidates} for o, a in moves)


def test_the_batched_teacher_forced_forward_gives_the_step_by_step_loss(glove_obs, graphs, val_seen):
    config = replaced(TINY, recipe="teacher_forced")
    policy = tiny_policy(glove_obs.views, graphs)
    policy.model.train()  # dropout is 0 in the tiny config: the two must agree exactly up to float error
    batched, stats = imitation_loss(policy, val_seen[:6], graphs, _set(config, "runtime.batched_forward=true"), seed=0)
    grads = torch.autograd.grad(batched, list(policy.model.global_score.parameters()))
    stepwise, stats_step = imitation_loss(policy, val_seen[:6], graphs, _set(config, "runtime.batched_forward=false"),
                                          seed=0)
    grads_step = torch.autograd.grad(stepwise, list(policy.model.global_score.parameters()))
    assert stats["steps"] == stats_step["steps"] > 6
    assert torch.allclose(batched, stepwise, atol=1e-5)
    assert all(torch.allclose(a, b, atol=1e-5) for a, b in zip(grads, grads_step))
    # In groups of rows of similar graph size, each padded to its own largest, sharing the instructions' keys and
    # values: the same loss, and the same gradients everywhere, the text's projection and cross-attention included.
    params = [p for p in policy.model.parameters() if p.requires_grad]
    stepwise, _ = imitation_loss(policy, val_seen[:6], graphs, _set(config, "runtime.batched_forward=false"), seed=0)
    grads_step = torch.autograd.grad(stepwise, params, allow_unused=True)
    for buckets in (3, 100):
        grouped, _ = imitation_loss(policy, val_seen[:6], graphs, _set(config, f"runtime.forward_buckets={buckets}"),
                                    seed=0)
        grads_grouped = torch.autograd.grad(grouped, params, allow_unused=True)
        assert torch.allclose(grouped, stepwise, atol=1e-5)
        assert [g is None for g in grads_grouped] == [g is None for g in grads_step]
        assert all(torch.allclose(a, b, atol=1e-5) for a, b in zip(grads_grouped, grads_step) if a is not None)
    text_proj = next(i for i, p in enumerate(params) if p is policy.model.text.proj.weight)
    assert grads_step[text_proj].abs().sum() > 0  # the comparison above covers the shared projections


def test_the_groups_of_a_batch_project_each_instruction_once_per_cross_attention(monkeypatch, glove_obs, graphs,
                                                                                 val_seen):
    policy = tiny_policy(glove_obs.views, graphs)
    projected, real = [], packing.keys_values
    monkeypatch.setattr(packing, "keys_values", lambda attn, *args: projected.append(attn) or real(attn, *args))
    config = replaced(TINY, recipe="teacher_forced", forward_buckets=3)
    imitation_loss(policy, val_seen[:6], graphs, config, seed=0)
    cross = [m.cross_attn for m in policy.model.modules() if isinstance(m, CrossModalLayer)]
    of_text = [attn for attn in projected if any(attn is c for c in cross)]  # not the local self-attention's
    assert len(cross) >= 2 and sorted(map(id, of_text)) == sorted(map(id, cross))


def test_the_first_step_weight_scales_the_action_loss_of_the_first_decisions_only(glove_obs, graphs, val_seen):
    config = replaced(TINY, recipe="teacher_forced", loss_lambda=1.0)
    policy = tiny_policy(glove_obs.views, graphs)
    policy.model.eval()
    episodes = val_seen[:6]
    plain, stats = imitation_loss(policy, episodes, graphs, config, seed=0)
    # The first decisions alone: one step per episode, averaged over the whole rollout's steps as above.
    first, first_stats = imitation_loss(policy, episodes, graphs, _set(config, "rollout.max_steps=1"), seed=0)
    first_sum = first * first_stats["steps"]
    for batched in (True, False):
        weighted, weighted_stats = imitation_loss(
            policy, episodes, graphs, _set(config, "loss.first_step_weight=3.0", f"runtime.batched_forward={batched}"),
            seed=0)
        assert weighted_stats["steps"] == stats["steps"]  # every step counted once in the average
        assert torch.allclose(weighted * stats["steps"], plain * stats["steps"] + 2.0 * first_sum, atol=1e-4)
    assert first_stats["steps"] == len(episodes) < stats["steps"]


def test_the_branch_weight_adds_each_branch_s_own_cross_entropy():
    # Two rows; nodes: stop, then map nodes 1-3 (node 3 not allowed in row 0: the planner gives it -inf). Row 0's
    # teacher node 2 is reached through candidate slot 1; row 1's teacher says stop (local slot 0).
    out = {"logits": torch.tensor([[0.1, 0.2, 0.3, float("-inf")], [0.5, 0.1, 0.0, -0.2]]),
           "global_logits": torch.tensor([[0.0, 1.0, 2.0, float("-inf")], [1.0, 0.0, 0.5, 0.2]]),
           "local_logits": torch.tensor([[0.3, 1.5, -0.5], [2.0, 0.0, float("-inf")]])}
    batch = {"first_hop": torch.tensor([[0, 2, 1, 1], [0, 1, 1, 1]]), "local_step": torch.tensor([0, 3])}
    target = torch.tensor([2, 0])
    fused = imitation.ActionLoss()(out, batch, target)
    assert torch.isclose(fused, F.cross_entropy(out["logits"], target, reduction="sum"))
    with_branches = imitation.ActionLoss(branch_weight=0.5)(out, batch, target)
    global_ce = -torch.log_softmax(torch.tensor([0.0, 1.0, 2.0]), 0)[2] - torch.log_softmax(
        torch.tensor([1.0, 0.0, 0.5, 0.2]), 0)[0]  # node 3 of row 0 takes no probability
    local_ce = -torch.log_softmax(torch.tensor([0.3, 1.5, -0.5]), 0)[1] - torch.log_softmax(
        torch.tensor([2.0, 0.0]), 0)[0]
    assert torch.isclose(with_branches, fused + 0.5 * (global_ce + local_ce))
    # The first-step weight scales a first decision's whole action loss, its branches' included.
    both = imitation.ActionLoss(first_step_weight=3.0, branch_weight=0.5)(out, batch, target)
    row0 = imitation.ActionLoss(branch_weight=0.5)({k: v[:1] for k, v in out.items()},
                                                   {k: v[:1] for k, v in batch.items()}, target[:1])
    assert torch.isclose(both, with_branches + 2.0 * row0)


def test_the_local_branch_s_target_is_the_candidate_toward_the_teacher_s_node(glove_obs, graphs, val_seen):
    policy = tiny_policy(glove_obs.views, graphs)
    env = BatchEnv(graphs)
    obs = env.reset(val_seen[:8])
    policy.reset(obs)
    checked = 0
    for _ in range(4):
        active = [o for o in obs if not o.done]
        batch = policy.inputs(active)
        target = teacher_targets(policy, active, batch, graphs)
        slot = imitation.first_hop_slots(batch, target)
        for i, (o, k) in enumerate(zip(active, target.tolist())):
            if k == 0:
                assert slot[i] == 0
                continue
            route = policy.maps[o.instr_id].action(o.viewpoint, k)
            assert o.candidates[int(slot[i]) - 1].viewpoint_id == route[0]
            checked += 1
        actions = {o.instr_id: policy.maps[o.instr_id].action(o.viewpoint, k) for o, k in zip(active, target.tolist())}
        obs = env.step([actions.get(o.instr_id) for o in obs])
    assert checked >= 8


def test_cached_teacher_rows_give_the_loss_of_a_fresh_rollout_for_every_instruction_of_a_path(glove_obs, graphs,
                                                                                             val_seen):
    config = replaced(TINY, recipe="teacher_forced")
    policy = tiny_policy(glove_obs.views, graphs)
    policy.model.eval()
    # Two instructions of one path (R2R has three per path), and other paths.
    first = val_seen[0]
    twin = next(e for e in val_seen[1:] if e.path == first.path and e.instr_id != first.instr_id)
    episodes = [first, *val_seen[3:6]]
    cache = imitation.TeacherCache(64)
    fresh, _ = imitation_loss(policy, episodes, graphs, config, seed=0)
    built, _ = imitation_loss(policy, episodes, graphs, config, seed=0, cache=cache)
    assert len(cache.rows) == len({cache.key(e) for e in episodes}) and cache.bytes > 0
    again, _ = imitation_loss(policy, episodes, graphs, config, seed=0, cache=cache)
    assert torch.allclose(fresh, built, atol=1e-6) and torch.allclose(fresh, again, atol=1e-6)
    # The twin's rows come from the cache, with its own instruction: the loss of its own fresh rollout.
    swapped = [twin, *val_seen[3:6]]
    assert torch.allclose(imitation_loss(policy, swapped, graphs, config, seed=0, cache=cache)[0],
                          imitation_loss(policy, swapped, graphs, config, seed=0)[0], atol=1e-6)
    assert len(cache.rows) == len({cache.key(e) for e in episodes})
    # A full cache stops growing and keeps working.
    small = imitation.TeacherCache(0)
    imitation_loss(policy, episodes, graphs, config, seed=0, cache=small)
    assert not small.rows and small.bytes == 0


def test_size_buckets_cover_every_row_once_in_order_of_size_and_trim_cuts_only_padding():
    sizes = torch.tensor([5, 2, 9, 2, 7, 3, 1])
    buckets = imitation.size_buckets(sizes, 3)
    rows = torch.cat(buckets)
    assert sorted(rows.tolist()) == list(range(7)) and len(buckets) == 3
    assert sizes[rows].tolist() == sorted(sizes.tolist())
    assert len(imitation.size_buckets(sizes, 50)) == 7
    mask = torch.zeros(2, 6, dtype=torch.bool)
    mask[0, :3], mask[1, :2] = True, True
    batch = {"node_mask": mask, "node_dist": torch.ones(2, 6, 6), "local_mask": torch.ones(2, 4, dtype=torch.bool),
             "cand_mask": torch.zeros(2, 2, dtype=torch.bool), "text_mask": torch.ones(2, 5, dtype=torch.bool),
             "local_step": torch.tensor([3, 4])}
    batch.update({k: torch.zeros(2, 6) for k in imitation.PADDED["node"][1] if k not in batch})
    batch.update({k: torch.zeros(2, 4) for k in imitation.PADDED["local"][1] if k not in batch})
    batch.update({k: torch.zeros(2, 2) for k in imitation.PADDED["cand"][1] if k not in batch})
    batch["text_ids"] = torch.zeros(2, 5)
    cut = imitation.trim(batch)
    assert cut["node_feats"].shape == (2, 3) and cut["node_dist"].shape == (2, 3, 3)
    assert cut["local_feats"].shape == (2, 4) and cut["cand_node"].shape == (2, 1) and cut["text_ids"].shape == (2, 5)
    assert torch.equal(cut["local_step"], batch["local_step"])


def test_the_local_branch_updating_only_stop_and_candidates_gives_the_same_outputs(glove_obs, graphs, val_seen):
    policy = tiny_policy(glove_obs.views, graphs)
    model = policy.model.eval()
    env = BatchEnv(graphs)
    obs = env.reset(val_seen[:5])
    policy.reset(obs)
    batch = policy.inputs(obs)
    with torch.no_grad():
        full, fast = model(batch, pretraining=True), model(batch)
    width = 1 + batch["cand_mask"].shape[1]
    assert full["local"].shape[1] == batch["local_mask"].shape[1] > width == fast["local"].shape[1]
    updated = torch.as_tensor(batch["local_mask"][:, :width] & (batch["local_kind"][:, :width] < 2))
    assert not updated.all()  # some rows have fewer candidates than the widest: views follow their last one
    assert torch.allclose(full["local"][:, :width][updated], fast["local"][updated], atol=1e-5)
    assert not fast["local"][~updated].any()  # the views among the first tokens are not computed
    for key in ("logits", "confidence"):
        assert torch.allclose(full[key], fast[key], atol=1e-5), key
    assert "deviation" in full and "deviation" not in fast


def test_the_graph_bias_is_gasa_applied_to_each_distance():
    torch.manual_seed(0)
    planner = GlobalPlanner(ModelConfig(hidden=32, heads=4, feature_dim=51))
    dist = torch.rand(2, 5, 5) * 20
    expected = planner.gasa(dist.unsqueeze(-1) / 10.0).permute(0, 3, 1, 2)
    assert torch.allclose(planner.graph_bias(dist), expected, atol=1e-6)


def test_padded_rows_change_no_value_and_keep_the_shapes_few():
    assert [grid_rows(m) for m in (1, 15, 16, 17, 100, 1000, 1025)] == [1, 15, 16, 18, 104, 1024, 1152]
    sizes = {grid_rows(m) for m in range(512, 8193)}
    assert len(sizes) <= 4 * 8 + 1 and all(grid_rows(m) <= m * 1.125 for m in range(16, 5000))
    torch.manual_seed(0)
    lin = Linear(24, 40)
    x = torch.randn(3, 37, 24, requires_grad=True)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        padded = lin(x)
        plain = torch.nn.functional.linear(x, lin.weight, lin.bias)
    assert padded.shape == (3, 37, 40) and torch.allclose(padded.float(), plain.float(), atol=1e-2)
    grad, = torch.autograd.grad(padded.float().sum(), x)
    assert torch.allclose(grad, lin.weight.sum(0).expand_as(x), atol=0.05)
    assert torch.equal(lin(x), torch.nn.functional.linear(x, lin.weight, lin.bias))  # no autocast: plain


def test_a_chain_of_maps_on_padded_rows_gives_the_values_and_gradients_of_each_map_padded_alone():
    torch.manual_seed(0)
    ffn = torch.nn.Sequential(Linear(24, 96), torch.nn.GELU(), Linear(96, 24))
    x = torch.randn(3, 37, 24, requires_grad=True)  # 111 rows: padded to 112
    with torch.autocast("cpu", dtype=torch.bfloat16):
        once = on_grid_rows(ffn, x)  # one pad and one cut for the three maps
        each = ffn(x)  # each Linear pads and cuts its own rows
    assert once.shape == each.shape == (3, 37, 24) and once.dtype == each.dtype == torch.bfloat16
    assert torch.equal(once, each)
    grads = [torch.autograd.grad(out.float().square().sum(), [x, ffn[0].weight]) for out in (once, each)]
    assert all(torch.equal(a, b) for a, b in zip(*grads))
    assert torch.equal(on_grid_rows(ffn, x), ffn(x))  # no autocast: the map itself


def test_fast_dropout_keeps_each_element_with_probability_one_minus_p_and_preserves_the_mean():
    torch.manual_seed(0)
    drop = FastDropout(0.1).train()
    x = torch.ones(200, 1000, requires_grad=True)
    y = drop(x)
    kept = (y != 0).float()
    assert kept.mean().item() == pytest.approx(0.9, abs=0.003)
    assert y.mean().item() == pytest.approx(1.0, abs=0.005)
    assert torch.allclose(y[y != 0], torch.full_like(y[y != 0], 1 / 0.9))
    # Every one of the four 15-bit lanes of a 64-bit draw drops at the same rate (a lane with a stuck bit would not).
    for lane in range(4):
        assert kept.flatten()[lane::4].mean().item() == pytest.approx(0.9, abs=0.005)
    y.sum().backward()
    assert torch.equal(x.grad, y.detach())  # the gradient is the mask, scaled
    assert torch.equal(drop.eval()(x), x)
    with pytest.raises(ValueError, match="dropout"):
        FastDropout(1.0)


def test_environmental_dropout_drops_the_same_channels_of_every_view_and_node_of_a_decision(glove_obs, graphs,
                                                                                          val_seen):
    model = tiny_policy(glove_obs.views, graphs, feature_dropout=0.5).model.train()
    node, local = torch.rand(64, 5, 51) + 0.5, torch.rand(64, 7, 51) + 0.5  # no zero of their own
    node_out, local_out = model.environment_dropout(node, local)
    dropped = node_out[:, 0] == 0  # (64, 51): the channels dropped in each row
    assert torch.equal(node_out == 0, dropped[:, None].expand_as(node)) and torch.equal(
        local_out == 0, dropped[:, None].expand_as(local))
    assert dropped.float().mean().item() == pytest.approx(0.5, abs=0.05)
    assert len({tuple(row.tolist()) for row in dropped}) == 64  # a fresh mask per decision
    assert torch.allclose(node_out[~dropped[:, None].expand_as(node)], 2 * node[~dropped[:, None].expand_as(node)])
    # In evaluation, and with the option off, the features pass untouched; the option changes what training sees.
    assert all(a is b for a, b in zip(model.eval().environment_dropout(node, local), (node, local)))
    off = tiny_policy(glove_obs.views, graphs).model.train()
    assert all(a is b for a, b in zip(off.environment_dropout(node, local), (node, local)))
    policy = tiny_policy(glove_obs.views, graphs, feature_dropout=0.5)
    env = BatchEnv(graphs)
    obs = env.reset(val_seen[:4])
    policy.reset(obs)
    batch = {k: torch.as_tensor(v) for k, v in policy.inputs(obs).items()}
    with torch.no_grad():
        evaluated = policy.model.eval()(batch)["logits"]
        trained = policy.model.train()(batch)["logits"]
    assert not torch.equal(evaluated, trained)


def test_keys_and_values_per_instruction_equal_multihead_attention():
    torch.manual_seed(0)
    layer = CrossModalLayer(32, 4, 0.0).eval()
    x, text = torch.randn(5, 7, 32), torch.randn(3, 9, 32)
    mask = torch.ones(3, 9, dtype=torch.bool)
    mask[1, 5:] = False
    index = torch.tensor([0, 1, 1, 2, 0])
    expected = layer.cross_attn(x, text[index], text[index], key_padding_mask=~mask[index], need_weights=False)[0]
    assert torch.allclose(layer.attend_text(x, Instructions(text, mask, index)), expected, atol=1e-6)


def test_the_gradients_through_shared_instructions_are_the_same_bits_every_time():
    torch.manual_seed(0)
    layer = CrossModalLayer(64, 4, 0.0).eval()
    x, text = torch.randn(96, 9, 64), torch.randn(5, 30, 64, requires_grad=True)
    mask = torch.ones(5, 30, dtype=torch.bool)
    index = torch.randint(0, 5, (96,))
    grads = [torch.autograd.grad(layer.attend_text(x, Instructions(text, mask, index)).square().sum(), text)[0]
             for _ in range(4)]
    assert all(torch.equal(grads[0], g) for g in grads[1:])


def test_self_attention_with_a_bias_equals_multihead_attention_and_runs_in_float32_under_autocast():
    torch.manual_seed(0)
    layer = CrossModalLayer(32, 4, 0.0).eval()
    x, bias = torch.randn(3, 6, 32), torch.randn(3, 4, 6, 6)
    mask = torch.ones(3, 6, dtype=torch.bool)
    mask[2, 4:] = False
    additive = torch.zeros(3, 4, 6, 6).masked_fill(~mask[:, None, None, :], float("-inf")) + bias
    expected = layer.self_attn(x[:, :2], x, x, attn_mask=additive[:, :, :2].reshape(12, 2, 6), need_weights=False)[0]
    assert torch.allclose(attend(layer.self_attn, layer.heads, x[:, :2], x, additive[:, :, :2]), expected, atol=1e-6)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        low = attend(layer.self_attn, layer.heads, x[:, :2], x, additive[:, :, :2])
    assert torch.allclose(low.float(), expected, atol=0.05)


def test_a_layer_ignores_masked_tokens_with_and_without_a_bias():
    torch.manual_seed(0)
    layer = CrossModalLayer(32, 4, 0.0).eval()
    x, text, bias = torch.randn(3, 6, 32), torch.randn(3, 5, 32), torch.randn(3, 4, 6, 6)
    mask, text_mask = torch.ones(3, 6, dtype=torch.bool), torch.ones(3, 5, dtype=torch.bool)
    mask[1, 3:] = False
    other = x.clone()
    other[1, 3:] = torch.randn(3, 32) * 10  # what the masked tokens hold must not reach the real ones
    words = Instructions(text, text_mask, torch.arange(len(text)))
    for b in (None, bias):
        out, out_other = layer(x, mask, words, b), layer(other, mask, words, b)
        assert torch.allclose(out[mask], out_other[mask], atol=1e-6)
    # At the real tokens, the layer written out on the padded tokens with a full (B, heads, N, N) additive mask of
    # zeros and -inf (+ bias); zeros at the padding, where nothing is computed.
    for b in (None, bias):
        additive = torch.zeros(3, 4, 6, 6).masked_fill(~mask[:, None, None, :], float("-inf"))
        h = layer.norms[0](x + attend(layer.self_attn, layer.heads, x, x, additive if b is None else additive + b))
        h = layer.norms[1](h + layer.attend_text(h, words))
        out = layer(x, mask, words, b)
        assert torch.allclose(out[mask], layer.norms[2](h + layer.ffn(h))[mask], atol=1e-6)
        assert not out[~mask].any()
    assert not torch.allclose(layer(x, mask, words, bias)[mask], layer(x, mask, words)[mask])


def test_packed_tokens_are_the_real_ones_in_order_and_unpack_with_zeros_at_the_padding():
    x = torch.arange(2 * 4 * 3, dtype=torch.float32).reshape(2, 4, 3)
    mask = torch.tensor([[True, True, False, False], [True, False, True, True]])
    tokens = Tokens(mask)
    assert torch.equal(tokens.pack(x), x[mask])
    unpacked = tokens.unpack(tokens.pack(x))
    assert torch.equal(unpacked[mask], x[mask]) and not unpacked[~mask].any()
    shifted = tokens.map(lambda rows: rows + 1, x)
    assert torch.equal(shifted[mask], x[mask] + 1) and not shifted[~mask].any()


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(0, 5), min_size=1, max_size=40), st.integers(1, 9))
def test_distinct_rows_are_found_exactly(picks, width):
    pool = torch.randn(6, width, generator=torch.Generator().manual_seed(width))
    pool[0] = 0.0  # an objectless view
    rows = pool[picks]
    first, inverse = distinct(rows)
    assert torch.equal(rows[first][inverse], rows)
    assert sorted(first.tolist()) == sorted({picks.index(p) for p in picks})  # the first occurrence of each
    assert len(first) == len(torch.unique(rows, dim=0))


def test_rows_that_share_a_key_and_differ_are_still_told_apart(monkeypatch):
    monkeypatch.setattr(packing, "_key_weights", lambda width: torch.zeros(width, dtype=torch.float64))  # one key
    rows = torch.tensor([[1.0, 2.0], [0.0, 0.0], [1.0, 2.0], [3.0, 0.0]])
    first, inverse = distinct(rows)
    assert torch.equal(rows[first][inverse], rows) and sorted(first.tolist()) == [0, 1, 3]


def test_rows_of_another_type_than_float32_are_told_apart_in_their_own():
    rows = torch.tensor([[1.0, 0.0], [1.0 + 1e-12, 0.0], [1.0, 0.0]], dtype=torch.float64)  # alike in float32
    first, inverse = distinct(rows)
    assert torch.equal(rows[first][inverse], rows) and sorted(first.tolist()) == [0, 1]


def test_a_map_of_distinct_rows_gives_the_values_and_gradients_of_the_map_of_every_row():
    torch.manual_seed(0)
    fn = torch.nn.Sequential(Linear(7, 16), torch.nn.LayerNorm(16))
    x = torch.randn(4, 7)[torch.tensor([[0, 1, 0, 2, 3], [3, 3, 1, 0, 2]])]  # (2, 5, 7), rows repeated
    x[0, 4] = 0.0
    weights = torch.randn(2, 5, 16)
    out, plain = map_distinct(fn, x), fn(x)
    assert torch.allclose(out, plain, atol=1e-6)
    grads = torch.autograd.grad((out * weights).sum(), list(fn.parameters()))
    expected = torch.autograd.grad((plain * weights).sum(), list(fn.parameters()))
    assert all(torch.allclose(a, b, atol=1e-5) for a, b in zip(grads, expected))
    x.requires_grad_(True)  # not data: through the map whole, so that each row gets its own gradient
    grad, = torch.autograd.grad((map_distinct(fn, x) * weights).sum(), x)
    assert torch.allclose(grad, torch.autograd.grad((fn(x) * weights).sum(), x)[0], atol=1e-5)


def test_alike_tokens_pack_once_and_unpack_at_each_of_them():
    x = torch.arange(2 * 4 * 3, dtype=torch.float32).reshape(2, 4, 3)
    mask = torch.tensor([[True, True, True, False], [True, False, True, True]])
    alike = torch.tensor([[5, 7, 5, 7], [7, 9, 9, 5]])  # the padding's id is never read
    tokens = Tokens(mask, alike)
    assert torch.equal(tokens.pack(x), x.reshape(-1, 3)[[0, 1, 6]])  # the first real token of each id
    unpacked = tokens.unpack(tokens.pack(x))
    assert torch.equal(unpacked[mask], x.reshape(-1, 3)[[0, 1, 0, 1, 6, 0]]) and not unpacked[~mask].any()


def test_the_local_branch_projects_alike_context_tokens_once_with_the_same_outputs_and_gradients(
        monkeypatch, glove_obs, graphs, val_seen):
    """Against its one layer run on every token's own keys and values, a few steps into real rollouts (where
    objectless views at one heading repeat)."""
    policy = tiny_policy(glove_obs.views, graphs)
    model, local = policy.model, policy.model.local_planner
    env = BatchEnv(graphs)
    obs = env.reset(val_seen[:6])
    policy.reset(obs)
    obs = env.step([o.candidates[0].viewpoint_id for o in obs])
    batch = policy.inputs(obs)
    words, width = model.instructions(batch), 1 + batch["cand_mask"].shape[1]
    args = batch["local_feats"], batch["local_angle"], batch["local_kind"], batch["local_mask"]
    seen, layer_forward = {}, local.layers[0].forward

    def spy(*a, **k):  # the ids the layer is given
        seen["alike"] = k["alike"]
        return layer_forward(*a, **k)

    monkeypatch.setattr(local.layers[0], "forward", spy)
    out = local(*args, words, batch["local_step"], width)
    monkeypatch.undo()
    mask = batch["local_mask"]
    assert len(Tokens(mask, seen["alike"]).index) < 0.9 * int(mask.sum())  # some tokens were alike
    feats, angle, kind, _ = args
    x = local.feat(feats) + local.angle(angle) + local.kind(kind) + local.step(batch["local_step"])[:, None]
    updated = mask[:, :width] & (kind[:, :width] < 2)
    expected = local.layers[0](x, mask, words, queries=updated)
    assert torch.allclose(out, expected, atol=1e-5)
    weights, params = torch.randn(out.shape), [p for p in local.parameters() if p.requires_grad]
    grads = torch.autograd.grad((out * weights).sum(), params, retain_graph=True)
    expected_grads = torch.autograd.grad((expected * weights).sum(), params)
    assert all(torch.allclose(a, b, atol=1e-5) for a, b in zip(grads, expected_grads))


def test_a_layer_on_packed_tokens_has_the_outputs_and_gradients_of_one_on_padded_tokens():
    """Against nn.MultiheadAttention and the FFN run on every token, padding included: the padding reaches
    neither a real token's output nor any gradient."""
    torch.manual_seed(0)
    layer = CrossModalLayer(32, 4, 0.0).eval()
    x, text = torch.randn(4, 7, 32), torch.randn(2, 9, 32, requires_grad=True)
    mask, text_mask = torch.ones(4, 7, dtype=torch.bool), torch.ones(2, 9, dtype=torch.bool)
    mask[1, 4:], mask[3, 2:], text_mask[0, 5:] = False, False, False
    index = torch.tensor([0, 1, 0, 1])

    def padded(x, text):
        h = x + layer.self_attn(x, x, x, key_padding_mask=~mask, need_weights=False)[0]
        h = layer.norms[0](h)
        t = text[index]
        h = layer.norms[1](h + layer.cross_attn(h, t, t, key_padding_mask=~text_mask[index], need_weights=False)[0])
        return layer.norms[2](h + layer.ffn(h))

    params = list(layer.parameters())
    out = layer(x, mask, Instructions(text, text_mask, index))
    expected = padded(x, text)
    assert torch.allclose(out[mask], expected[mask], atol=1e-5)
    weights = torch.randn(out.shape)  # a loss on the real tokens only
    grads = torch.autograd.grad((out * weights)[mask].sum(), [text, *params])
    expected_grads = torch.autograd.grad((expected * weights)[mask].sum(), [text, *params])
    assert all(torch.allclose(a, b, atol=1e-5) for a, b in zip(grads, expected_grads))
    assert not grads[0][0, 5:].any()  # nothing flows to the instruction's padding
    with torch.autocast("cpu", dtype=torch.bfloat16):  # packed rows padded to the grid's sizes, as in training
        low = layer(x, mask, Instructions(text, text_mask, index))
    assert torch.allclose(low[mask].float(), expected[mask], atol=0.1) and not low[~mask].any()


def test_a_local_layer_the_weights_lack_is_grown_near_the_identity_and_the_others_load_as_saved():
    from stratxplore.model import StratXplorePlanner
    from stratxplore.train.checkpoint import load_matching_weights

    torch.manual_seed(0)
    shallow = StratXplorePlanner(replace(TINY.model, local_layers=1))
    deep = StratXplorePlanner(replace(TINY.model, local_layers=2))
    taken = load_matching_weights(deep, {"model": shallow.state_dict()})
    assert not any(k.startswith("local_planner.layers.1.") for k in taken)
    assert torch.equal(deep.local_planner.layers[0].ffn[3].weight, shallow.local_planner.layers[0].ffn[3].weight)
    grown = deep.local_planner.layers[1].eval()
    for out in (grown.self_attn.out_proj, grown.cross_attn.out_proj, grown.ffn[3]):
        assert not out.weight.any() and not out.bias.any()
    # Its three branches add nothing: it passes its input through its LayerNorms only.
    x, text = torch.randn(2, 5, TINY.model.hidden), torch.randn(2, 4, TINY.model.hidden)
    mask, text_mask = torch.ones(2, 5, dtype=torch.bool), torch.ones(2, 4, dtype=torch.bool)
    out = grown(x, mask, Instructions(text, text_mask, torch.arange(len(text))))
    assert torch.allclose(out, grown.norms[2](grown.norms[1](grown.norms[0](x))), atol=1e-6)
    # Loading a stack whole leaves every layer as saved (the global branch's layers here).
    assert torch.equal(deep.global_planner.layers[0].ffn[3].weight, shallow.global_planner.layers[0].ffn[3].weight)
    assert deep.global_planner.layers[0].ffn[3].weight.any()


def test_text_adapter_layers_start_as_the_identity_and_ignore_padding(glove_obs, graphs, val_seen):
    from stratxplore.model import StratXplorePlanner
    from stratxplore.train.checkpoint import load_matching_weights

    torch.manual_seed(0)
    plain = StratXplorePlanner(TINY.model).eval()
    adapted = StratXplorePlanner(replace(TINY.model, text_adapter_layers=2)).eval()
    taken = load_matching_weights(adapted, {"model": plain.state_dict()})
    assert not any(k.startswith("text.adapter.") for k in taken)
    policy = tiny_policy(glove_obs.views, graphs)
    obs = BatchEnv(graphs).reset(val_seen[:3])
    policy.reset(obs)
    batch = {k: torch.as_tensor(v) for k, v in policy.inputs(obs).items()}
    out = adapted(batch)["logits"]
    assert torch.equal(out, plain(batch)["logits"])  # a planner trained without them loads unchanged
    # Their output maps get gradients at once, so they learn from the identity.
    out[torch.isfinite(out)].square().sum().backward()
    assert all(layer.self_attn.out_proj.weight.grad.any() and layer.ffn[2].weight.grad.any()
               for layer in adapted.text.adapter)
    # Trained (here: random output maps), a token's output does not depend on the padding after the instruction.
    layer = TextLayer(16, 4, 0.0).eval()
    with torch.no_grad():
        for out_map in (layer.self_attn.out_proj, layer.ffn[2]):
            out_map.weight.normal_()
    x = torch.randn(2, 6, 16)
    mask = torch.tensor([[True] * 4 + [False] * 2, [True] * 6])
    assert torch.allclose(layer(x, mask)[0, :4], layer(x[:1, :4], mask[:1, :4])[0], atol=1e-5)
    assert not torch.allclose(layer(x, mask), x)


def junction_with_stairs():
    """v0 is a junction (v1 east, v2 up a flight of stairs to the north, v3 west); v4 lies east of v1."""
    points = [(0, 0, 0), (1, 0, 0), (0, 2, 1.5), (-1, 0, 0), (2, 0, 0)]
    return make_graph(points, [(0, 1), (0, 2), (0, 3), (1, 4)])


def test_geometry_inputs_on_a_hand_made_graph():
    graph = junction_with_stairs()
    graphs = {"toy": graph}
    ep = Episode("toy_0", "toy", 0, ("v0", "v1", "v4"), 0.0, "walk east past the stairs")
    policy = tiny_policy(lambda scan, viewpoint: np.zeros((36, TINY.model.feature_dim), np.float32), graphs)
    env = BatchEnv(graphs)
    obs = env.reset([ep])
    policy.reset(obs)
    batch = policy.inputs(obs)
    names = [c.viewpoint_id for c in obs[0].candidates]
    assert names == ["v1", "v2", "v3"]
    geometry = batch["local_angle"][0, 1:4, 4:].numpy()  # distance / 5, height change / 3, neighbours / 5, 1
    np.testing.assert_allclose(geometry, [[1 / 5, 0, 2 / 5, 1], [2.5 / 5, 1.5 / 3, 1 / 5, 1], [1 / 5, 0, 1 / 5, 1]],
                               atol=1e-6)
    assert batch["local_angle"].shape[-1] == 8 and not batch["local_angle"][0, 4:, 4:].any()  # context tokens
    assert batch["local_step"].tolist() == [0]
    m = policy.maps["toy_0"]
    pose = batch["node_pose"][0, 1:len(m.nodes) + 1, 5:].numpy()  # route distance / 10, hops / 10, current
    order = [m.index[v] for v in ("v0", "v1", "v2", "v3")]
    np.testing.assert_allclose(pose[order], [[0, 0, 1], [0.1, 0.1, 0], [0.25, 0.1, 0], [0.1, 0.1, 0]], atol=1e-6)
    obs = env.step(["v1"])
    batch = policy.inputs(obs)
    pose = batch["node_pose"][0, 1:len(m.nodes) + 1, 5:].numpy()
    np.testing.assert_allclose(pose[m.index["v2"]], [0.35, 0.2, 0], atol=1e-6)  # back through the junction
    np.testing.assert_allclose(pose[m.index["v1"]], [0, 0, 1], atol=1e-6)
    assert batch["local_step"].tolist() == [1]
    # The legacy layout (no geometry) keeps the old widths.
    legacy = tiny_policy(policy.views, graphs, geometry=False)
    legacy.reset(env.reset([ep]))
    batch = legacy.inputs(env.observations())
    assert batch["local_angle"].shape[-1] == 4 and batch["node_pose"].shape[-1] == 5


def test_the_two_confidence_targets_on_a_hand_made_path():
    # v0 - v1 - v2 - v3 on a line, v4 seven metres past v3; the reference is v0 v1 v2, the agent at v1.
    graph = make_graph([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0), (10, 0, 0)], [(0, 1), (1, 2), (2, 3), (3, 4)])
    d = graph.distances
    reference = [0, 1, 2]
    # Paper: 1 - d_c / d_max, d_c the candidate's distance to the nearest reference node.
    np.testing.assert_allclose(confidence_targets(d[[0, 2]][:, reference].min(1), 3.0), [1, 1])
    np.testing.assert_allclose(confidence_targets(np.array([d[3, 2], d[4, 2]]), 3.0), [2 / 3, 0])
    # Progress: going back to v0 keeps the agent near the reference (so the paper's target says 1) but loses
    # progress; going on to v2 is on a shortest path to the goal.
    remaining = remaining_reference(reference, {0, 1})
    assert remaining == [2]
    cands = [0, 2]
    y = progress_targets(d[1, cands], d[cands, 2], d[1, 2], d[cands][:, remaining].min(1))
    np.testing.assert_array_equal(y, [0, 1])
    # Past the goal at v3: walking back to v2 is progress; v4 is not.
    remaining = remaining_reference(reference, {0, 1, 2, 3})
    y = progress_targets(d[3, [2, 4]], d[[2, 4], 2], d[3, 2], d[[2, 4]][:, remaining].min(1))
    np.testing.assert_array_equal(y, [1, 0])
    assert not off_course(d[3, remaining].min()) and off_course(d[4, remaining].min())


def test_the_remaining_path_target_falls_where_the_progress_target_cannot():
    # v0 - v1 - v2 - v3 on a line, v4 seven metres past v3, v5 a dead end 4 m off v1; the reference v0 v1 v2.
    graph = make_graph([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0), (10, 0, 0), (1, 4, 0)],
                       [(0, 1), (1, 2), (2, 3), (3, 4), (1, 5)])
    d, reference = graph.distances, [0, 1, 2]
    # At v1 (v0 and v1 passed): back to v0 is 2 m from the remaining v2, on to v2 is on it, v5 is 5 m away.
    remaining = remaining_reference(reference, {0, 1})
    np.testing.assert_allclose(remaining_targets(d[[0, 2, 5]][:, remaining].min(1), 3.0), [1 / 3, 1, 0])
    # The paper's target scores walking back as highly as going on.
    np.testing.assert_allclose(confidence_targets(d[[0, 2]][:, reference].min(1), 3.0), [1, 1])
    # Lost at v5 (v0, v1 passed): its only candidate v1 leads back onto the path, so the progress target is 1
    # there, as from every node but the goal; the remaining-path target says how far the way back is.
    here, cands = 5, [1]
    assert off_course(d[here, remaining].min())
    assert progress_targets(d[here, cands], d[cands, 2], d[here, 2], d[cands][:, remaining].min(1)).max() == 1
    np.testing.assert_allclose(remaining_targets(d[cands][:, remaining].min(1), 3.0), [2 / 3])
    # Deeper in the dead end (a node 6 m off v1): still 1 for progress, 0 for the remaining path.
    deeper = make_graph([(1, 0, 0), (2, 0, 0), (1, 4, 0), (1, 6, 0)], [(0, 1), (0, 2), (2, 3)])
    dd = deeper.distances
    assert progress_targets(dd[3, [2]], dd[[2], 1], dd[3, 1], dd[[2]][:, [1]].min(1)).max() == 1
    np.testing.assert_allclose(remaining_targets(dd[[2]][:, [1]].min(1), 3.0), [0])


def test_confidence_labels_follow_the_chosen_variant():
    graph = make_graph([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0), (10, 0, 0)], [(0, 1), (1, 2), (2, 3), (3, 4)])
    graphs = {"toy": graph}
    ep = Episode("toy_0", "toy", 0, ("v0", "v1", "v2"), 0.0, "walk on")
    env = BatchEnv(graphs)
    env.reset([ep])
    obs = env.step(["v1"])
    refs, visited = {"toy_0": [0, 1, 2]}, {"toy_0": {0, 1}}
    paper = confidence_labels(obs, graphs, refs, visited, 3, "paper", 3.0)
    progress = confidence_labels(obs, graphs, refs, visited, 3, "progress", 3.0)
    remaining = confidence_labels(obs, graphs, refs, visited, 3, "remaining", 3.0)
    assert [c.viewpoint_id for c in obs[0].candidates] == ["v0", "v2"]
    assert paper[0].tolist() == [1, 1, 0] and progress[0].tolist() == [0, 1, 0]
    np.testing.assert_allclose(remaining[0].tolist(), [1 / 3, 1, 0], rtol=1e-6)


@pytest.mark.parametrize("schedule", ["linear", "cosine", "constant"])
def test_learning_rate_schedules(schedule):
    config = replaced(TINY, lr_schedule=schedule, warmup_steps=10, lr_min=0.1)
    factors = [lr_factor(config, s, 110) for s in range(110)]
    assert factors[0] == pytest.approx(0.1) and factors[9] == pytest.approx(1.0)
    assert all(a <= b for a, b in zip(factors[:10], factors[1:10]))
    if schedule == "constant":
        assert all(f == 1.0 for f in factors[9:])
        return
    assert all(a >= b for a, b in zip(factors[10:], factors[11:]))  # decays, never rises
    assert factors[10] == pytest.approx(1.0) and lr_factor(config, 110, 110) == pytest.approx(0.1)
    halfway = lr_factor(config, 60, 110)
    assert halfway == pytest.approx(0.1 + 0.9 * (0.5 if schedule == "linear" else 0.5 * (1 + math.cos(math.pi / 2))))


def test_duet_end_at_the_step_limit_goes_to_the_most_stop_worthy_visited_node(glove_obs, graphs, val_seen):
    sample = val_seen[:12]
    plain = tiny_policy(glove_obs.views, graphs)
    free = run_agent(_agent(plain), sample, graphs, max_steps=4, progress=False)
    ended = tiny_policy(glove_obs.views, graphs)
    ended.step_limit = 4
    limited = run_agent(_agent(ended), sample, graphs, max_steps=4, progress=False)
    differ = [(a, b) for a, b in zip(free, limited) if a["trajectory"] != b["trajectory"]]
    assert differ  # some episodes were still going at the limit
    for a, b in differ:  # those ended at their best-scored visited viewpoint instead of moving on
        scores = ended.stop_probability[b["instr_id"]]
        assert b["trajectory"][-1][0] == max(scores, key=scores.get)
        assert b["trajectory"][-1][0] in {t[0] for t in a["trajectory"]}


def _agent(policy):
    from stratxplore.agents.policy import PolicyAgent

    return PolicyAgent(policy)


def test_a_checkpoint_from_before_the_geometry_inputs_loads_with_the_old_layout(tmp_path, glove_obs, graphs,
                                                                               val_seen):
    from stratxplore.model.config import LEGACY
    from stratxplore.model.weights import load_planner
    from stratxplore.train.checkpoint import save_weights

    old = tiny_policy(glove_obs.views, graphs, **LEGACY)
    path = save_weights(tmp_path / "old.weights.pt", replaced(TINY, model=old.model.config), old.model)
    state = torch.load(path, weights_only=True)
    for key in LEGACY:  # what a file of that release holds: none of the newer fields, and a removed one
        del state["config"]["model"][key]
    state["config"]["teacher_prob"] = [1.0, 0.5]
    torch.save(state, path)
    model, _ = load_planner(path, "cpu")
    assert {k: getattr(model.config, k) for k in LEGACY} == LEGACY
    env = BatchEnv(graphs)
    obs = env.reset(val_seen[:3])
    old.reset(obs)
    batch = old.inputs(obs)
    old.model.eval(), model.eval()
    with torch.no_grad():
        assert torch.equal(old.model(batch)["logits"], model(batch)["logits"])


def test_the_released_training_variant():
    """`train --released-variant`: the softmax confidence target (MSE) and DP's swapped classes."""
    from stratxplore.cli.main import _train_config, build_parser
    from stratxplore.recovery.targets import DEVIATED, ON_TRACK, RECOVERING
    from stratxplore.train.pretrain import deviation_classes

    args = build_parser().parse_args(["train", "--out", "x", "--released-variant", "--config", "configs/tiny.yaml"])
    config = _train_config(args)
    assert (config.loss.confidence_target, config.loss.deviation_labels) == ("softmax", "swapped")
    plain = _train_config(build_parser().parse_args(["train", "--out", "x", "--config", "configs/tiny.yaml"]))
    assert (plain.loss.confidence_target, plain.loss.deviation_labels) == ("progress", "paper")
    path = [ON_TRACK, DEVIATED, DEVIATED, RECOVERING, ON_TRACK]
    assert deviation_classes(path) == [0, 1, 1, 2, 0] and deviation_classes(path, swapped=True) == [0, 2, 2, 1, 0]
    graph = make_graph([(0, 0, 0), (1, 0, 0), (2, 0, 0), (3, 0, 0), (10, 0, 0)], [(0, 1), (1, 2), (2, 3), (3, 4)])
    graphs = {"toy": graph}
    env = BatchEnv(graphs)
    env.reset([Episode("toy_0", "toy", 0, ("v0", "v1", "v2"), 0.0, "walk on")])
    obs = env.step(["v1"])
    softmax = confidence_labels(obs, graphs, {"toy_0": [0, 1, 2]}, {"toy_0": {0, 1}}, 3, "softmax", 3.0)
    assert softmax[0].tolist() == [0.5, 0.5, 0]  # both candidates lie on the reference: equal shares
    with pytest.raises(ValueError, match="confidence_target"):
        replaced(TINY, confidence_target="sigmoid")


def test_a_reflected_episode_is_the_episode_in_the_mirror_image_of_its_house():
    """``mirror_rows`` of the teacher-forced rows in a house are the rows of the same walk in the house reflected
    about the agent's start axis (x -> -x, headings negated): what the augmentation claims to show the planner."""
    graph = junction_with_stairs()
    mirror = make_graph([(-x, y, z) for x, y, z in graph.positions.tolist()], [(0, 1), (0, 2), (0, 3), (1, 4)])
    views = lambda scan, viewpoint: np.zeros((36, TINY.model.feature_dim), np.float32)  # noqa: E731

    def rows(g, heading):
        graphs = {"toy": g}
        ep = Episode("toy_0", "toy", 0, ("v0", "v1", "v4"), heading, "turn left and walk past the stairs")
        policy = tiny_policy(views, graphs)
        steps = imitation.teacher_rollout(policy, [ep], graphs, max_steps=5, variant="progress", d_max=3.0)
        return imitation.episode_rows(steps, [ep])["toy_0"]

    (ours, target, conf), (theirs, target_m, conf_m) = rows(graph, 0.4), rows(mirror, -0.4)
    reflected = mirror_rows(ours)
    assert torch.equal(target, target_m) and torch.allclose(conf, conf_m)
    assert len(target) == 3  # two moves and the stop
    for key in ours:
        if key not in ("local_angle", "local_feats"):
            assert torch.allclose(reflected[key].float(), theirs[key].float(), atol=1e-5), key
    assert not torch.allclose(ours["node_pose"], theirs["node_pose"], atol=1e-3)  # the house is not symmetric
    # Stop and candidate tokens in the same order; the panorama's 36 views as a set (view k of one house is view
    # -k of the other).
    kind = ours["local_kind"]
    for row in range(len(target)):
        first = kind[row] == 2
        a, b = reflected["local_angle"][row], theirs["local_angle"][row]
        assert torch.allclose(a[~first], b[~first], atol=1e-5)
        as_set = lambda t: torch.tensor(sorted(map(tuple, (t[first].round(decimals=4) + 0.0).tolist())))  # noqa: E731
        assert first.sum() == 36 and torch.allclose(as_set(a), as_set(b), atol=1e-4)
    assert swap_left_right("Turn left, then right.") == "Turn right, then left."
    # Through the planner: the loss of the reflected episode is the loss of the walk in the mirror house with the
    # swapped instruction (the views' order differs, which attention does not see).
    text = "turn left and walk past the stairs on your right"
    ep = Episode("toy_0", "toy", 0, ("v0", "v1", "v4"), 0.4, text)
    policy = tiny_policy(views, {"toy": graph})
    policy.model.eval()
    kw = dict(max_steps=5, variant="progress", d_max=3.0)
    reflected = imitation.teacher_forced(policy, [ep], {"toy": graph}, mirror=frozenset(["toy_0"]), **kw)

    def in_mirror_house(instruction):  # a fresh policy (the same weights): it keeps each episode's tokens
        policy = tiny_policy(views, {"toy": mirror})
        policy.model.eval()
        return imitation.teacher_forced(policy, [replace(ep, heading=-0.4, instruction=instruction)],
                                        {"toy": mirror}, **kw)

    there, plain = in_mirror_house(swap_left_right(text)), in_mirror_house(text)
    assert torch.allclose(reflected.ce, there.ce, atol=1e-5) and torch.allclose(reflected.conf, there.conf, atol=1e-5)
    assert not torch.allclose(plain.ce, there.ce, atol=1e-4)  # the words matter to the planner


def test_the_mirror_ensemble_judges_a_house_and_its_mirror_image_alike():
    """With ``mirror_ensemble`` the planner's step in a house, and the same step in the house's mirror image with
    left and right swapped, get the same scores and confidences; one pass alone does not (its weights are not
    symmetric), so the test would fail if the second pass were not reflected."""
    graph = junction_with_stairs()
    mirror = make_graph([(-x, y, z) for x, y, z in graph.positions.tolist()], [(0, 1), (0, 2), (0, 3), (1, 4)])
    views = lambda scan, viewpoint: np.zeros((36, TINY.model.feature_dim), np.float32)  # noqa: E731
    text = "turn left and walk past the stairs on your right"

    def first_step(g, heading, instruction, ensemble):
        graphs = {"toy": g}
        policy = NeuralPolicy(tiny_policy(views, graphs).model, views, graphs, mirror_ensemble=ensemble)
        obs = BatchEnv(graphs).reset([Episode("toy_0", "toy", 0, ("v0", "v1", "v4"), heading, instruction)])
        policy.reset(obs)
        out = policy.evaluate(obs)[0]
        return np.array(sorted(out.node_scores.items())), out.confidences

    for ensemble, alike in ((True, True), (False, False)):
        (nodes, conf), (nodes_m, conf_m) = (first_step(graph, 0.4, text, ensemble),
                                            first_step(mirror, -0.4, swap_left_right(text), ensemble))
        assert nodes[:, 0].tolist() == nodes_m[:, 0].tolist()
        same = (np.allclose(nodes[:, 1].astype(float), nodes_m[:, 1].astype(float), atol=1e-5)
                and np.allclose(conf, conf_m, atol=1e-5))
        assert same == alike, ensemble
    with pytest.raises(ValueError, match="panorama"):
        NeuralPolicy(tiny_policy(views, {"toy": graph}, local_branch="objects").model, views, {"toy": graph},
                     mirror_ensemble=True).forward({}, [text])


def test_the_opening_bias_is_beta_cos_of_each_candidate_to_the_named_turn_at_first_steps_only():
    headings = torch.tensor([0.0, math.pi / 2, -math.pi / 2, math.pi])  # ahead, right, left, behind
    angles = torch.stack([headings.cos(), headings.sin()], -1).expand(4, 4, 2)
    mask = torch.tensor([[True] * 4, [True] * 4, [True] * 4, [True, True, False, False]])
    texts = ["Turn left at the sofa.", "Walk past the sofa.", "Turn around.", "Turn right and stop."]
    bias = opening_bias(angles, mask, torch.tensor([0, 0, 1, 0]), texts, 1.5)
    assert torch.allclose(bias[0], torch.tensor([0.0, -1.5, 1.5, 0.0]), atol=1e-6)  # left: +beta west, -beta east
    assert bias[1].abs().max() == 0 and bias[2].abs().max() == 0  # no named move; not the first step
    assert torch.allclose(bias[3], torch.tensor([0.0, 1.5, 0.0, 0.0]), atol=1e-6)  # right, padding left at zero


def test_the_opening_prior_moves_only_the_first_steps_candidate_scores():
    """On a junction (v1 east, v2 north up stairs, v3 west; the agent faces north), "turn left" raises the west
    node's fused score by beta and lowers the east one's by beta at the first step; the second step, and an
    instruction that names no move, score as without the prior."""
    graphs = {"toy": junction_with_stairs()}
    views = lambda scan, viewpoint: np.zeros((36, TINY.model.feature_dim), np.float32)  # noqa: E731
    model = tiny_policy(views, graphs).model

    def scores(instruction, beta):
        policy, env = NeuralPolicy(model, views, graphs, opening_prior=beta), BatchEnv(graphs)
        obs = env.reset([Episode("toy_0", "toy", 0, ("v0", "v1", "v4"), 0.0, instruction)])
        policy.reset(obs)
        steps = []
        for move in ("v1", None):
            with torch.no_grad():
                logits = policy.forward(policy.inputs(obs), [instruction])["logits"][0]
            steps.append(dict(zip(["stop", *policy.maps["toy_0"].nodes], logits.tolist())))
            obs = env.step([move])
        return steps

    text = "turn left and walk up the stairs"
    (first, second), (first_0, second_0) = scores(text, 1.5), scores(text, 0.0)
    assert first["v0"] == first_0["v0"] == float("-inf")  # where the agent stands: no move
    change = {node: first[node] - first_0[node] for node in first if node != "v0"}
    assert change == pytest.approx({"stop": 0.0, "v1": -1.5, "v2": 0.0, "v3": 1.5}, abs=1e-5)
    assert second == pytest.approx(second_0)
    assert scores("walk up the stairs", 1.5)[0] == pytest.approx(scores("walk up the stairs", 0.0)[0])
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="opening_prior"):
            NeuralPolicy(model, views, graphs, opening_prior=bad)


def test_the_mirrored_episodes_of_a_batch_are_drawn_by_seed_and_instruction(val_seen):
    episodes = val_seen[:400]
    half = mirrored(episodes, 7, 0.5)
    assert half == mirrored(list(reversed(episodes)), 7, 0.5)  # not by batch row
    assert half != mirrored(episodes, 8, 0.5)
    assert 150 < len(half) < 250
    assert mirrored(episodes, 7, 0.0) == frozenset() and len(mirrored(episodes, 7, 1.0)) == len(episodes)
    with pytest.raises(ValueError, match="panorama"):
        replaced(TINY, mirror_prob=0.5, model=replace(TINY.model, local_branch="bev"))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        replaced(TINY, mirror_prob=1.5)


def test_the_mirror_augmentation_reflects_the_chosen_episodes_of_the_loss(glove_obs, graphs, val_seen):
    config = replaced(TINY, recipe="teacher_forced")
    policy = tiny_policy(glove_obs.views, graphs)
    policy.model.eval()
    episodes = val_seen[:6]
    plain, _ = imitation_loss(policy, episodes, graphs, config, seed=0)
    every, _ = imitation_loss(policy, episodes, graphs, _set(config, "augment.mirror_prob=1.0"), seed=0)
    assert not torch.allclose(plain, every)
    # Reflected by hand, one episode at a time, the same sum.
    ep = episodes[0]
    alone = [imitation.teacher_forced(policy, [e], graphs, max_steps=config.rollout.max_steps,
                                      variant=config.loss.confidence_target, d_max=config.loss.d_max,
                                      mirror=frozenset([e.instr_id])) for e in episodes]
    total = sum(a.ce for a in alone) / sum(a.steps for a in alone)
    both = imitation.teacher_forced(policy, episodes, graphs, max_steps=config.rollout.max_steps,
                                    variant=config.loss.confidence_target, d_max=config.loss.d_max,
                                    mirror=frozenset(e.instr_id for e in episodes))
    assert torch.allclose(both.ce / both.steps, total, atol=1e-5)
    with pytest.raises(ValueError, match="batched"):
        imitation.teacher_forced(policy, [ep], graphs, max_steps=3, variant="progress", d_max=3.0, batched=False,
                                 mirror=frozenset([ep.instr_id]))


def test_first_view_dropout_hides_the_views_of_the_chosen_episodes_first_decision_only(glove_obs, graphs, val_seen):
    episodes = val_seen[:6]
    policy = tiny_policy(glove_obs.views, graphs)
    policy.model.eval()
    steps = imitation.teacher_rollout(policy, episodes[:1], graphs, max_steps=15, variant="progress", d_max=3.0)
    rows = imitation.episode_rows(steps, episodes[:1])[episodes[0].instr_id][0]
    hidden = hide_first_views(rows)
    assert len(rows["local_step"]) > 2 and rows["local_step"][0] == 0
    for key in rows:
        if key in ("node_feats", "local_feats"):
            assert rows[key][0].abs().sum() > 0 and hidden[key][0].abs().sum() == 0, key
            assert torch.equal(hidden[key][1:], rows[key][1:]), key
        else:
            assert torch.equal(hidden[key], rows[key]), key
    # Through the loss: every episode blind changes it; in houses whose views hold nothing, it changes nothing.
    config = replaced(TINY, recipe="teacher_forced")
    plain, _ = imitation_loss(policy, episodes, graphs, config, seed=0)
    blind, _ = imitation_loss(policy, episodes, graphs, _set(config, "augment.first_view_dropout=1.0"), seed=0)
    assert not torch.allclose(plain, blind)
    empty = tiny_policy(lambda scan, viewpoint: np.zeros((36, TINY.model.feature_dim), np.float32), graphs)
    empty.model.load_state_dict(policy.model.state_dict())
    empty.model.eval()
    assert torch.allclose(imitation_loss(empty, episodes, graphs, config, seed=0)[0],
                          imitation_loss(empty, episodes, graphs, _set(config, "augment.first_view_dropout=1.0"),
                                         seed=0)[0])
    # Drawn per episode and seed, independently of the mirror augmentation's draw.
    many = val_seen[:400]
    half = blind_starts(many, 7, 0.5)
    assert half == blind_starts(list(reversed(many)), 7, 0.5) and 150 < len(half) < 250
    assert half != mirrored(many, 7, 0.5)
    with pytest.raises(ValueError, match=r"first_view_dropout must be in \[0, 1\]"):
        replaced(TINY, first_view_dropout=-0.1)
    with pytest.raises(ValueError, match="batched"):
        replaced(TINY, first_view_dropout=0.5, batched_forward=False)


def test_an_instruction_is_read_from_its_episode_though_another_split_used_its_instr_id(glove_obs, graphs, val_seen):
    # R4R numbers its paths per split ("0_0" names an episode of val_seen and one of val_unseen), so one policy run
    # over two splits meets the same instr_id twice, with two instructions.
    first, second = val_seen[0], replace(val_seen[0], instruction=val_seen[1].instruction)
    reused, fresh = tiny_policy(glove_obs.views, graphs), tiny_policy(glove_obs.views, graphs)
    run_agent(_agent(reused), [first], graphs, max_steps=2, progress=False)
    texts = []
    for policy in (reused, fresh):
        obs = BatchEnv(graphs).reset([second])
        policy.reset(obs)
        texts.append(policy.inputs(obs)["text_ids"].tolist())
    assert texts[0] == texts[1] == [fresh.tokenizer.encode(second.instruction, len(texts[1][0]))]
    assert run_agent(_agent(reused), [second], graphs, max_steps=4, progress=False) == \
        run_agent(_agent(fresh), [second], graphs, max_steps=4, progress=False)


@pytest.mark.slow
def test_the_opening_prior_chosen_for_a_checkpoint_is_saved_beside_it_and_read_unless_told_otherwise(
        tmp_path, source, graphs):
    """A checkpoint with no saved ``policy`` settings runs without the prior; one saved beside it is read by
    ``from_checkpoint`` (and so by every agent and study), an explicit BETA wins, and a bad file names itself."""
    from stratxplore.agents.neural import load_policy_settings, save_policy_settings
    from stratxplore.data.errors import DataError

    committed = ROOT / "results" / "checkpoints" / "default.weights.pt"
    checkpoint = tmp_path / "run.weights.pt"
    checkpoint.symlink_to(committed)
    assert load_policy_settings(checkpoint) == {}
    assert NeuralPolicy.from_checkpoint(checkpoint, source, graphs).opening_prior == 0.0
    saved = save_policy_settings(checkpoint, 1.5, chosen_on="val_seen")
    assert saved == tmp_path / "run.settings.json"
    assert load_policy_settings(checkpoint) == {"opening_prior": 1.5}
    assert NeuralPolicy.from_checkpoint(checkpoint, source, graphs).opening_prior == 1.5
    assert NeuralPolicy.from_checkpoint(checkpoint, source, graphs, opening_prior=0.0).opening_prior == 0.0
    for text, problem in (('{"policy": {"settings": {"opening_prior": -1}}}', "must be a number >= 0"),
                          ('{"policy": {"settings": {"opening_prior": "1.5"}}}', "must be a number >= 0"),
                          ('{"policy": {"settings": {"beta": 1.5}}}', "unknown inference options"),
                          ('{"policy": {"opening_prior": 1.5}}', "a section is an object with its settings"),
                          ('{"opening_prior": 1.5}', "not a section of a settings file"), ("{", "not a settings file")):
        saved.write_text(text)
        with pytest.raises(DataError, match=problem) as err:
            load_policy_settings(checkpoint)
        assert str(saved) in str(err.value)
    with pytest.raises(ValueError, match="opening_prior"):
        save_policy_settings(checkpoint, float("nan"))
    # the committed checkpoint's is the BETA its pipeline's prior stage chose, and the agents by name run with it
    from stratxplore.agents.factory import AgentOptions, PlannerOptions, make_agent

    chosen = json.loads((ROOT / "results" / "default_prior" / "result.json").read_text())["chosen"]
    assert load_policy_settings(committed) == {"opening_prior": chosen}
    assert make_agent("neural", source, graphs, AgentOptions(checkpoint=committed)).policy.opening_prior == chosen
    off = make_agent("stratxplore", source, graphs,
                     AgentOptions(checkpoint=committed, planner=PlannerOptions(opening_prior=0.0)))
    assert off.policy.opening_prior == 0.0
