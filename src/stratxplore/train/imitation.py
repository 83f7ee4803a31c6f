"""Imitation learning: roll a batch of episodes out with the planner and supervise every step.

Teacher, from any node: at the goal, stop; elsewhere the node v of the agent's map on the best route to the goal,
the one minimising (known-route length from the agent to v) + (geodesic distance from v to the goal) among the nodes
the planner may choose: the frontiers, and the visited nodes when ``model.revisit`` (so a goal already passed is
walked back to, then stopped at).

Per batch (``recipe="duet"``, DUET's recipe) two rollouts:
- teacher-forced: the agent follows the teacher, so every state is known before the planner runs, and all the steps
  go through it as one batch (``batched_forward``; step by step gives the same loss);
- sampled: the agent takes a sample of the planner's distribution over stopping and its current candidates (never
  a far frontier), and every state it reaches is labelled by the teacher. This is where it sees being off course.
``recipe="teacher_forced"`` keeps the first only.

Loss: ``lambda * CE(action) + (1 - lambda) * confidence loss``, each averaged over agent-steps, the sampled steps
weighted by ``sample_weight``. The confidence target is ``"progress"`` (``recovery.targets.progress_targets``,
binary cross-entropy) or ``"paper"`` (``1 - d_c / d_max``, d_c the candidate's distance to the nearest reference
node, mean squared error).
"""

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from ..agents.neural import NeuralPolicy
from ..data.r2r import Episode
from ..env.batch import BatchEnv, Observation
from ..env.graph import NavGraph
from ..recovery.targets import confidence_targets, progress_targets, remaining_reference
from .config import TrainConfig


def teacher_targets(policy: NeuralPolicy, observations: Sequence[Observation], batch: dict,
                    graphs: Mapping[str, NavGraph]) -> torch.Tensor:
    """(B,) index into the map's nodes (0 = stop) of the teacher's action for each observation."""
    targets = torch.zeros(len(observations), dtype=torch.long)
    allowed_all = batch["node_allowed"].cpu().numpy()
    for i, o in enumerate(observations):
        graph = graphs[o.scan]
        goal = graph.node(o.episode.goal)
        if o.node == goal:
            continue
        m = policy.maps[o.instr_id]
        _, dist_here, _ = m.shortest(m.index[o.viewpoint])
        allowed = allowed_all[i, 1:len(m.nodes) + 1]
        to_goal = graph.distances[[graph.index[v] for v in m.nodes], goal]
        cost = np.where(allowed, dist_here + to_goal, np.inf)
        targets[i] = int(np.argmin(cost)) + 1
    return targets


def confidence_labels(observations: Sequence[Observation], graphs: Mapping[str, NavGraph], refs: dict,
                      visited: dict, width: int, variant: str, d_max: float) -> torch.Tensor:
    """(B, width) confidence target per candidate slot (zero past the candidates)."""
    out = torch.zeros(len(observations), width)
    for i, o in enumerate(observations):
        if not o.candidates:
            continue
        d = graphs[o.scan].distances
        cands = [c.ix for c in o.candidates]
        ref = refs[o.instr_id]
        if variant == "paper":
            y = confidence_targets(d[cands][:, ref].min(axis=1), d_max)
        else:
            goal = ref[-1]
            remaining = remaining_reference(ref, visited[o.instr_id])
            y = progress_targets(d[o.node, cands], d[cands, goal], d[o.node, goal], d[cands][:, remaining].min(axis=1))
        out[i, :len(cands)] = torch.from_numpy(np.asarray(y, np.float32))
    return out


def confidence_loss(out: dict, batch: dict, conf_target: torch.Tensor, variant: str) -> torch.Tensor:
    """The confidence loss summed over the rows (each row the mean over its candidates): MSE to the paper's
    target, or BCE to the progress target."""
    conf_target = conf_target.to(out["confidence"].device)
    if variant == "paper":
        per_slot = (out["confidence"].float() - conf_target) ** 2
    else:
        per_slot = F.binary_cross_entropy_with_logits(out["confidence_logits"].float(), conf_target, reduction="none")
    mask = batch["cand_mask"].float()
    return ((per_slot * mask).sum(1) / mask.sum(1).clamp(min=1)).sum()


@dataclass
class Supervision:
    """What one rollout contributes: summed losses over its agent-steps, and how many there were."""

    ce: torch.Tensor
    conf: torch.Tensor
    steps: int
    correct: int = 0

    @staticmethod
    def of(out: dict, batch: dict, target: torch.Tensor, conf_target: torch.Tensor, variant: str) -> "Supervision":
        target = target.to(out["logits"].device)
        ce = F.cross_entropy(out["logits"].float(), target, reduction="sum")
        conf = confidence_loss(out, batch, conf_target, variant)
        correct = int((out["logits"].detach().argmax(-1) == target).sum())
        return Supervision(ce, conf, len(target), correct)

    def __add__(self, other: "Supervision") -> "Supervision":
        return Supervision(self.ce + other.ce, self.conf + other.conf, self.steps + other.steps,
                           self.correct + other.correct)


class Labeller:
    """The labels of a rollout's states: called with a step's active observations, it updates the maps and returns
    the planner's inputs, the teacher's actions and the confidence targets (``variant``) there."""

    def __init__(self, policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                 variant: str, d_max: float):
        self.policy, self.graphs, self.variant, self.d_max = policy, graphs, variant, d_max
        self.refs = {ep.instr_id: [graphs[ep.scan].node(v) for v in ep.path] for ep in episodes}
        self.visited: dict[str, set[int]] = {ep.instr_id: set() for ep in episodes}

    def __call__(self, active: Sequence[Observation]) -> tuple[dict, torch.Tensor, torch.Tensor]:
        for o in active:
            self.visited[o.instr_id].add(o.node)
        batch = self.policy.inputs(active)
        target = teacher_targets(self.policy, active, batch, self.graphs)
        conf = confidence_labels(active, self.graphs, self.refs, self.visited, batch["cand_mask"].shape[1],
                                 self.variant, self.d_max)
        return batch, target, conf


def teacher_forced(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], *,
                   max_steps: int, variant: str, d_max: float, batched: bool = True) -> Supervision:
    """Follow the teacher; with ``batched`` the planner runs once over every step of every episode."""
    env, label = BatchEnv(graphs), Labeller(policy, episodes, graphs, variant, d_max)
    obs = env.reset(episodes)
    policy.reset(obs)
    steps, total = [], None
    for _ in range(max_steps):
        active = [o for o in obs if not o.done]
        if not active:
            break
        batch, target, conf = label(active)
        if batched:
            steps.append((batch, target, conf))
        else:
            part = Supervision.of(policy.model(batch), batch, target, conf, variant)
            total = part if total is None else total + part
        actions = {o.instr_id: policy.maps[o.instr_id].action(o.viewpoint, int(k)) for o, k in zip(active, target)}
        obs = env.step([actions.get(o.instr_id) for o in obs])
    if batched:
        batch = concat_batches([b for b, _, _ in steps])
        target = torch.cat([t for _, t, _ in steps])
        conf = concat_padded([c for _, _, c in steps])
        total = Supervision.of(policy.model(batch), batch, target, conf, variant)
    return total


def sampled(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], *, max_steps: int,
            variant: str, d_max: float, seed: int) -> Supervision:
    """Act by samples over stop and the current candidates; the teacher labels every state reached. Each episode
    draws from its own generator, seeded by ``seed`` and its instr_id, so the samples do not depend on which
    process or batch row it is in."""
    generators = {ep.instr_id: torch.Generator().manual_seed(zlib.crc32(f"{seed}:{ep.instr_id}".encode()))
                  for ep in episodes}
    env, label = BatchEnv(graphs), Labeller(policy, episodes, graphs, variant, d_max)
    obs = env.reset(episodes)
    policy.reset(obs)
    total = None
    for _ in range(max_steps):
        active = [o for o in obs if not o.done]
        if not active:
            break
        batch, target, conf = label(active)
        out = policy.model(batch)
        part = Supervision.of(out, batch, target, conf, variant)
        total = part if total is None else total + part
        probs = torch.softmax(out["logits"].detach().float(), -1).cpu()
        cand_node = batch["cand_node"].cpu()
        actions = {}
        for i, o in enumerate(active):
            options = torch.cat([torch.zeros(1, dtype=torch.long), cand_node[i, :len(o.candidates)]])
            p = probs[i, options]
            k = int(options[torch.multinomial(p / p.sum(), 1, generator=generators[o.instr_id])])
            actions[o.instr_id] = None if k == 0 else policy.maps[o.instr_id].nodes[k - 1]
        obs = env.step([actions.get(o.instr_id) for o in obs])
    return total


def imitation_loss(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                   config: TrainConfig, seed: int, world: int = 1) -> tuple[torch.Tensor, dict]:
    """The loss of one batch (this process's shard of it when ``world`` > 1) and its statistics; ``seed`` fixes
    the sampled rollout (the trainer derives it from the run's seed and step).

    The averages over agent-steps divide by the steps of every process, and gradients are averaged over the
    processes afterwards, so the update is the one of the whole batch in one process."""
    kind = config.confidence_target
    tf = teacher_forced(policy, episodes, graphs, max_steps=config.max_steps, variant=kind, d_max=config.d_max,
                        batched=config.batched_forward)
    parts = [(tf, 1.0)]
    if config.recipe == "duet":
        parts.append((sampled(policy, episodes, graphs, max_steps=config.max_steps, variant=kind,
                              d_max=config.d_max, seed=seed), config.sample_weight))
    weighted_steps = torch.tensor([float(sum(w * p.steps for p, w in parts))])
    if world > 1:
        torch.distributed.all_reduce(weighted_steps)
    denominator = float(weighted_steps) / world
    ce = sum(w * p.ce for p, w in parts) / denominator
    conf = sum(w * p.conf for p, w in parts) / denominator
    loss = config.loss_lambda * ce + (1 - config.loss_lambda) * conf
    stats = {"loss": loss.item(), "ce": ce.item(), "confidence_loss": conf.item(),
             "accuracy": tf.correct / max(tf.steps, 1), "steps": tf.steps}
    if len(parts) > 1:
        stats.update(sampled_steps=parts[1][0].steps, sampled_accuracy=parts[1][0].correct / max(parts[1][0].steps, 1))
    return loss, stats


def concat_padded(tensors: Sequence[torch.Tensor]) -> torch.Tensor:
    """Concatenate along dim 0, zero-padding every other dim to the largest."""
    shape = [max(t.shape[d] for t in tensors) for d in range(1, tensors[0].dim())]
    out = tensors[0].new_zeros((sum(len(t) for t in tensors), *shape))
    row = 0
    for t in tensors:
        out[(slice(row, row + len(t)), *(slice(0, s) for s in t.shape[1:]))] = t
        row += len(t)
    return out


def concat_batches(batches: Sequence[dict]) -> dict:
    """Step batches of ``collate`` as one batch: rows stacked, padding (zeros, masks False) to the largest."""
    return {k: concat_padded([b[k] for b in batches]) for k in batches[0]}
