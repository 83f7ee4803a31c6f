"""Imitation learning: roll a batch of episodes out with the planner and supervise every step.

Teacher: at the goal, stop; elsewhere the frontier of the agent's map on the best route to the goal, i.e. the node
v minimising (known-route length from the agent to v) + (geodesic distance from v to the goal). When the next node
of the shortest path to the goal is a frontier, that is it; the teacher is defined from any node, so sampled
rollouts are supervised too. Actions follow the teacher with probability ``teacher_prob``, else a sample from the
planner. Loss: ``lambda * CE(action) + (1 - lambda) * MSE(S_conf, 1 - d_c / d_max)``, d_c the candidate's distance
to the nearest reference node.
"""

import random
from collections.abc import Mapping, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from ..agents.neural import NeuralPolicy
from ..data.r2r import Episode
from ..env.batch import BatchEnv
from ..env.graph import NavGraph
from ..recovery.targets import confidence_targets


def teacher_targets(policy: NeuralPolicy, observations, batch: dict, graphs: Mapping[str, NavGraph]) -> torch.Tensor:
    """(B,) index into the map's nodes (0 = stop) of the teacher's action for each observation."""
    targets = torch.zeros(len(observations), dtype=torch.long)
    for i, o in enumerate(observations):
        graph = graphs[o.scan]
        goal = graph.node(o.episode.goal)
        if o.node == goal:
            continue
        m = policy.maps[o.instr_id]
        _, dist_here, _ = m.shortest(m.index[o.viewpoint])
        allowed = batch["node_allowed"][i, 1:len(m.nodes) + 1].cpu().numpy()
        to_goal = graph.distances[[graph.index[v] for v in m.nodes], goal]
        cost = np.where(allowed, dist_here + to_goal, np.inf)
        targets[i] = int(np.argmin(cost)) + 1
    return targets


def imitation_loss(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], *,
                   max_steps: int, teacher_prob: float, loss_lambda: float, d_max: float,
                   rng: random.Random) -> tuple[torch.Tensor, dict]:
    model = policy.model
    env = BatchEnv(graphs)
    obs = env.reset(episodes)
    policy.reset(obs)
    refs = {ep.instr_id: [graphs[ep.scan].node(v) for v in ep.path] for ep in episodes}
    ce_terms, mse_terms, correct, steps = [], [], 0, 0
    for _ in range(max_steps):
        active = [o for o in obs if not o.done]
        if not active:
            break
        batch = policy.inputs(active)
        out = model(batch)
        target = teacher_targets(policy, active, batch, graphs).to(out["logits"].device)
        ce_terms.append(F.cross_entropy(out["logits"], target, reduction="sum"))
        conf_target = torch.zeros_like(out["confidence"])
        for i, o in enumerate(active):
            d = graphs[o.scan].distances[[c.ix for c in o.candidates]][:, refs[o.instr_id]].min(axis=1)
            conf_target[i, :len(d)] = torch.from_numpy(confidence_targets(d, d_max))
        mask = batch["cand_mask"].float()
        per_agent = (((out["confidence"] - conf_target) ** 2) * mask).sum(1) / mask.sum(1).clamp(min=1)
        mse_terms.append(per_agent.sum())
        probs = torch.softmax(out["logits"].detach().float(), -1).cpu()
        target = target.cpu()
        chosen = []
        for i, o in enumerate(active):
            if rng.random() < teacher_prob:
                k = int(target[i])
            else:
                k = int(torch.multinomial(probs[i], 1, generator=None))
            correct += int(int(probs[i].argmax()) == int(target[i]))
            steps += 1
            m = policy.maps[o.instr_id]
            chosen.append(None if k == 0 else m.route(o.viewpoint, m.nodes[k - 1]))
        actions = {o.instr_id: a for o, a in zip(active, chosen)}
        obs = env.step([actions.get(o.instr_id) for o in obs])
    # Sums over the agent-steps, divided by the number of episodes: with equal shards, the mean over processes
    # is the loss of the combined batch, so averaged gradients equal one process's.
    n = len(episodes)
    ce, mse = torch.stack(ce_terms).sum() / n, torch.stack(mse_terms).sum() / n
    loss = loss_lambda * ce + (1 - loss_lambda) * mse
    return loss, {"loss": loss.item(), "ce": ce.item(), "mse": mse.item(), "accuracy": correct / max(steps, 1),
                  "steps": steps}
