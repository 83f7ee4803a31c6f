"""Imitation learning: roll a batch of episodes out with the planner and supervise every step with the
teacher's labels (``teacher``).

Per batch (``recipe="duet"``, DUET's recipe) two rollouts:
- teacher-forced: the agent follows the teacher, so every state is known before the planner runs, and all the steps
  go through it as one batch (``batched_forward``; step by step gives the same loss);
- sampled: the agent takes a sample of the planner's distribution over stopping and its current candidates (never
  a far frontier), and every state it reaches is labelled by the teacher. This is where it sees being off course.
``recipe="teacher_forced"`` keeps the first only; ``recipe="on_policy"`` replaces it with a greedy rollout, the
states the deployed planner reaches (where its confidence is judged).

Loss: ``lambda * CE(action) + (1 - lambda) * confidence loss``, each averaged over agent-steps, the sampled steps
weighted by ``sample_weight``, the first decision's CE by ``first_step_weight`` (``ActionLoss``, which can also
supervise each branch's own scores: ``branch_weight``). The confidence target is
``"progress"`` (``recovery.targets.progress_targets``, binary cross-entropy), ``"remaining"``
(``recovery.targets.remaining_targets``: the paper's target measured to the reference not yet passed, binary
cross-entropy) or ``"paper"`` (``1 - d_c / d_max``, d_c the candidate's distance to the nearest reference node, mean
squared error).
With ``trainable="confidence"`` the planner is frozen and the loss is the confidence loss alone: the head learns
on the planner's own states, and the planner's actions do not change.
"""

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from ..agents.mirror import mirror_rows, swap_left_right
from ..agents.neural import MAX_TEXT, NeuralPolicy
from ..data.r2r import Episode
from ..env.batch import BatchEnv, Observation
from ..env.graph import NavGraph
from .config import TrainConfig
from .first_view_dropout import blind_starts, hide_first_views
from .mirror import mirrored
from .teacher import Labeller


def confidence_loss(out: dict, batch: dict, conf_target: torch.Tensor, variant: str) -> torch.Tensor:
    """The confidence loss summed over the rows (each row the mean over its candidates): MSE to the paper's
    target (and to the released code's softmax), or BCE to the progress and remaining-path targets."""
    conf_target = conf_target.to(out["confidence"].device)
    if variant in ("paper", "softmax"):
        per_slot = (out["confidence"].float() - conf_target) ** 2
    else:
        per_slot = F.binary_cross_entropy_with_logits(out["confidence_logits"].float(), conf_target, reduction="none")
    mask = batch["cand_mask"].float()
    return ((per_slot * mask).sum(1) / mask.sum(1).clamp(min=1)).sum()


@dataclass(frozen=True)
class ActionLoss:
    """The action loss of a group of rows, summed over them (the caller averages over agent-steps).

    ``first_step_weight``: the CE of each episode's first decision counts this many times.
    ``branch_weight``: each branch's own scores are supervised too, with this weight each: the global branch's
    over the map's nodes (the teacher's node) and the local branch's over stop and the candidates (the first hop
    toward it). The fused scores mix the two per state (DUET's dynamic fusion), so neither branch alone must
    place the teacher's node first; at the first decision each alone is right far less often than the mix."""

    first_step_weight: float = 1.0
    branch_weight: float = 0.0

    def __call__(self, out: dict, batch: dict, target: torch.Tensor) -> torch.Tensor:
        ce = F.cross_entropy(out["logits"].float(), target, reduction="none")  # (R,)
        if self.branch_weight:
            ce = ce + self.branch_weight * (
                F.cross_entropy(out["global_logits"].float(), target, reduction="none")
                + F.cross_entropy(out["local_logits"].float(), first_hop_slots(batch, target), reduction="none"))
        if self.first_step_weight != 1.0:  # each step still counts once in the average's steps
            first = (batch["local_step"].to(target.device) == 0).float()
            ce = ce * (1 + (self.first_step_weight - 1) * first)
        return ce.sum()


def first_hop_slots(batch: dict, target: torch.Tensor) -> torch.Tensor:
    """(R,) the local branch's slot toward each row's node ``target`` (R,): its first hop's candidate slot + 1, or 0
    for stop."""
    return batch["first_hop"].to(target.device).gather(1, target[:, None]).squeeze(1)


@dataclass
class Supervision:
    """What one rollout contributes: summed losses over its agent-steps, and how many there were."""

    ce: torch.Tensor
    conf: torch.Tensor
    steps: int
    correct: int = 0

    @staticmethod
    def of(out: dict, batch: dict, target: torch.Tensor, conf_target: torch.Tensor, variant: str,
           action: ActionLoss = ActionLoss()) -> "Supervision":
        target = target.to(out["logits"].device)
        ce = action(out, batch, target)
        conf = confidence_loss(out, batch, conf_target, variant)
        correct = int((out["logits"].detach().argmax(-1) == target).sum())
        return Supervision(ce, conf, len(target), correct)

    def __add__(self, other: "Supervision") -> "Supervision":
        return Supervision(self.ce + other.ce, self.conf + other.conf, self.steps + other.steps,
                           self.correct + other.correct)


class TeacherCache:
    """The teacher-forced rows of each reference path, kept for the run: the teacher's route, the planner's inputs
    along it and their labels depend on the path alone (not on the instruction nor on the weights), so they are
    built once, and the other instructions of the path (R2R has three) and every later epoch reuse them. Holds at
    most ``max_mb`` megabytes (about 100 kB a row; R2R train has about 28,000 rows)."""

    def __init__(self, max_mb: int):
        self.rows: dict[tuple, tuple] = {}
        self.bytes, self.max_bytes = 0, max_mb * 2 ** 20

    @staticmethod
    def key(ep: Episode) -> tuple:
        return ep.scan, tuple(ep.path), ep.heading

    def get(self, ep: Episode) -> tuple | None:
        return self.rows.get(self.key(ep))

    def put(self, ep: Episode, rows: tuple) -> None:
        inputs, target, conf = rows
        size = sum(t.numel() * t.element_size() for t in (*inputs.values(), target, conf))
        if self.key(ep) not in self.rows and self.bytes + size <= self.max_bytes:
            self.rows[self.key(ep)] = rows
            self.bytes += size


def teacher_forced(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], *,
                   max_steps: int, variant: str, d_max: float, teacher: str = "shortest", batched: bool = True,
                   buckets: int = 1, cache: TeacherCache | None = None, action: ActionLoss = ActionLoss(),
                   mirror: frozenset[str] = frozenset(), blind: frozenset[str] = frozenset()) -> Supervision:
    """Follow the teacher; with ``batched`` the planner runs once over every step of every episode (``buckets``
    times: once per group of rows of similar graph size), with the rows of paths in ``cache`` taken from it. The
    episodes named in ``mirror`` are seen reflected left to right (``train.mirror``), those in ``blind`` make their
    first decision without views (``train.first_view_dropout``); both batched only."""
    if not batched:
        if mirror or blind:
            raise ValueError("the mirror augmentation and first-view dropout need the batched teacher-forced "
                             "forward")
        total = None
        for batch, target, conf, _ in teacher_rollout(policy, episodes, graphs, max_steps, variant, d_max, teacher):
            part = Supervision.of(policy.model(batch), batch, target, conf, variant, action)
            total = part if total is None else total + part
        return total
    known = {ep.instr_id: cache.get(ep) for ep in episodes} if cache is not None else {}
    missing = [ep for ep in episodes if known.get(ep.instr_id) is None]
    if missing:
        fresh = episode_rows(teacher_rollout(policy, missing, graphs, max_steps, variant, d_max, teacher),
                             missing)
        for ep in missing:
            known[ep.instr_id] = fresh[ep.instr_id]
            if cache is not None:
                cache.put(ep, fresh[ep.instr_id])
    # Episode-major, whether the rows are fresh or cached, so that a resumed run sums them in the same order.
    batch, target, conf = stack([(episode_inputs(policy, ep, known[ep.instr_id][0], ep.instr_id in mirror,
                                                 ep.instr_id in blind), *known[ep.instr_id][1:]) for ep in episodes])
    return supervise(policy, {k: v.to(policy.device) for k, v in batch.items()}, target, conf, buckets, variant,
                     action)


def stack(rows: Sequence[tuple[dict, torch.Tensor, torch.Tensor]]) -> tuple[dict, torch.Tensor, torch.Tensor]:
    """(inputs, teacher's actions, confidence targets) of several batches as one, padded to the largest."""
    return (concat_batches([r for r, _, _ in rows]), torch.cat([t for _, t, _ in rows]),
            concat_padded([c for _, _, c in rows]))


def supervise(policy: NeuralPolicy, batch: dict, target: torch.Tensor, conf: torch.Tensor, buckets: int,
              variant: str, action: ActionLoss = ActionLoss()) -> Supervision:
    """The planner's losses over the rows of ``batch`` (states of one or more steps), in ``buckets`` forwards
    over rows of similar graph size. The instructions are encoded, and projected by each cross-attention, once for
    all the groups: each group holds rows of most of the batch's episodes."""
    total, words = None, policy.model.instructions(batch)
    for group in size_buckets(batch["node_mask"].sum(1).cpu(), buckets):
        on_device = group.to(policy.device)
        part, t, c = trim(take(batch, on_device)), target[group], conf[group]
        part_sup = Supervision.of(policy.model(part, words=words.rows(on_device)), part, t,
                                  c[:, :part["cand_mask"].shape[1]], variant, action)
        total = part_sup if total is None else total + part_sup
    return total


def teacher_rollout(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                    max_steps: int, variant: str, d_max: float, teacher: str = "shortest", env: BatchEnv | None = None):
    """Yield (inputs, teacher's actions, confidence targets) of each step of the teacher-forced rollout of
    ``episodes``, the agent following the ``teacher`` (in ``env`` when given: its trajectories are the walks)."""
    env, label = env or BatchEnv(graphs), Labeller(policy, episodes, graphs, variant, d_max, teacher)
    obs = env.reset(episodes)
    policy.reset(obs)
    for _ in range(max_steps):
        active = [o for o in obs if not o.done]
        if not active:
            break
        batch, target, conf = label(active)
        yield batch, target, conf, [o.instr_id for o in active]
        actions = {o.instr_id: policy.maps[o.instr_id].action(o.viewpoint, int(k)) for o, k in zip(active, target)}
        obs = env.step([actions.get(o.instr_id) for o in obs])


def episode_rows(steps, episodes: Sequence[Episode]) -> dict[str, tuple[dict, torch.Tensor, torch.Tensor]]:
    """A rollout's step batches regrouped per episode: its steps' inputs (text left out: it belongs to the
    instruction, the rest to the path) padded to its own largest, teacher's actions and confidence targets. On
    the CPU."""
    rows = {ep.instr_id: [] for ep in episodes}
    for batch, target, conf, ids in steps:
        cpu = {k: v.cpu() for k, v in batch.items() if not k.startswith("text_")}
        for i, instr_id in enumerate(ids):
            rows[instr_id].append(({k: v[i:i + 1] for k, v in cpu.items()}, target[i:i + 1], conf[i:i + 1]))
    out = {}
    for instr_id, steps_of in rows.items():
        inputs, target, conf = stack(steps_of)
        inputs = trim(inputs)
        out[instr_id] = (inputs, target, conf[:, :inputs["cand_mask"].shape[1]].clone())
    return out


def episode_inputs(policy: NeuralPolicy, ep: Episode, rows: dict, reflect: bool, blind: bool = False) -> dict:
    """An episode's teacher-forced rows with its instruction, or both reflected left to right; ``blind``: its first
    decision without views."""
    if blind:
        rows = hide_first_views(rows)
    if not reflect:
        return with_text(rows, policy.text_ids(ep))
    return with_text(mirror_rows(rows), policy.tokenizer.encode(swap_left_right(ep.instruction), MAX_TEXT))


def with_text(rows: dict, ids: Sequence[int]) -> dict:
    """An episode's input rows with its instruction on each."""
    n = len(rows["node_mask"])
    return {**rows, "text_ids": torch.tensor([ids], dtype=torch.long).expand(n, -1),
            "text_mask": torch.ones(n, len(ids), dtype=torch.bool)}


def size_buckets(sizes: torch.Tensor, buckets: int) -> list[torch.Tensor]:
    """The rows in ``buckets`` groups of about equal count, by increasing ``sizes`` (each row's node count), so
    each group is padded to its own largest graph: a rollout's late steps have 2 to 3 times the nodes of its first."""
    order = torch.argsort(sizes, stable=True)
    return [rows for rows in torch.tensor_split(order, min(buckets, len(order))) if len(rows)]


def take(batch: dict, rows: torch.Tensor) -> dict:
    return {k: v[rows] for k, v in batch.items()}


# Which dims of each planner input are padded, and the mask that says how far: what ``trim`` may cut.
PADDED = {"node": ("node_mask", ("node_feats", "node_pose", "node_step", "node_kind", "node_mask", "node_allowed",
                                 "first_hop", "node_dist")),
          "local": ("local_mask", ("local_feats", "local_angle", "local_kind", "local_mask")),
          "cand": ("cand_mask", ("cand_token", "cand_mask", "cand_node")),
          "text": ("text_mask", ("text_ids", "text_mask"))}


def trim(batch: dict) -> dict:
    """``batch`` with its padding cut to the largest row it holds (node_dist in both of its node dims); groups of
    inputs it does not hold (the text of a cached row) are skipped."""
    out = dict(batch)
    for mask_key, keys in PADDED.values():
        if mask_key not in batch:
            continue
        width = max(1, int(batch[mask_key].sum(1).max()))
        for k in keys:
            out[k] = out[k][:, :width]
    out["node_dist"] = out["node_dist"][:, :, :out["node_mask"].shape[1]]
    return out


def sampled(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], *, max_steps: int,
            variant: str, d_max: float, seed: int, teacher: str = "shortest", buckets: int = 1, greedy: bool = False,
            head_only: bool = False, action: ActionLoss = ActionLoss()) -> Supervision:
    """Act by samples over stop and the current candidates (``greedy``: act as the deployed planner does, its best
    node anywhere on the map); the teacher labels every state reached. Each episode draws from its own generator,
    seeded by ``seed`` and its instr_id, so the samples do not depend on which process or batch row it is in. The
    rollout runs without gradients; the states it reached are then supervised in one batched forward (as the
    teacher-forced ones): cheaper than a graph kept over every step. ``head_only`` (the planner frozen): only the
    confidence head is trained, on the inputs it read during the rollout, with no second forward."""
    generators = {ep.instr_id: torch.Generator().manual_seed(zlib.crc32(f"{seed}:{ep.instr_id}".encode()))
                  for ep in episodes}
    env, label = BatchEnv(graphs), Labeller(policy, episodes, graphs, variant, d_max, teacher)
    obs = env.reset(episodes)
    policy.reset(obs)
    steps, head_inputs, correct = [], [], 0
    for _ in range(max_steps):
        active = [o for o in obs if not o.done]
        if not active:
            break
        batch, target, conf = label(active)
        with torch.no_grad():
            out = policy.model(batch)
        correct += int((out["logits"].argmax(-1).cpu() == target).sum())
        if head_only:
            head_inputs.append((out["confidence_input"].float(), batch["cand_mask"], conf))
        else:
            steps.append((batch, target, conf))
        if greedy:
            actions = {o.instr_id: p.action(o) for o, p in zip(active, policy.decode(active, batch, out))}
        else:
            actions = sample_candidates(policy, active, batch, out, generators)
        obs = env.step([actions.get(o.instr_id) for o in obs])
    if head_only:
        features, mask, conf = (concat_padded(list(t)) for t in zip(*head_inputs))
        total = head_supervision(policy.model, features, mask, conf, variant)
    else:
        total = supervise(policy, *stack(steps), buckets, variant, action)
    return Supervision(total.ce, total.conf, total.steps, correct)


def sample_candidates(policy: NeuralPolicy, active: Sequence[Observation], batch: dict, out: dict,
                      generators: dict) -> dict:
    """Each agent's move drawn from the planner's distribution restricted to stopping and its candidates."""
    probs = torch.softmax(out["logits"].float(), -1).cpu()
    cand_node = batch["cand_node"].cpu()
    actions = {}
    for i, o in enumerate(active):
        options = torch.cat([torch.zeros(1, dtype=torch.long), cand_node[i, :len(o.candidates)]])
        p = probs[i, options]
        k = int(options[torch.multinomial(p / p.sum(), 1, generator=generators[o.instr_id])])
        actions[o.instr_id] = None if k == 0 else policy.maps[o.instr_id].nodes[k - 1]
    return actions


def head_supervision(model, features: torch.Tensor, mask: torch.Tensor, conf_target: torch.Tensor,
                     variant: str) -> Supervision:
    """The confidence loss alone, from what the confidence head read ((S, C, F) ``features``, (S, C) ``mask``):
    with the planner frozen, nothing before the head needs a forward again."""
    logits = model.confidence(features).squeeze(-1)
    out = {"confidence": torch.sigmoid(logits), "confidence_logits": logits}
    return Supervision(torch.zeros(()), confidence_loss(out, {"cand_mask": mask.to(logits.device)}, conf_target,
                                                        variant), len(mask))


def imitation_loss(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                   config: TrainConfig, seed: int, world: int = 1,
                   cache: TeacherCache | None = None) -> tuple[torch.Tensor, dict]:
    """The loss of one batch (this process's shard of it when ``world`` > 1) and its statistics; ``seed`` fixes
    the sampled rollout (the trainer derives it from the run's seed and step); ``cache`` keeps the teacher-forced
    rows of the paths seen.

    The averages over agent-steps divide by the steps of every process, and gradients are averaged over the
    processes afterwards, so the update is the one of the whole batch in one process."""
    kind, head_only = config.loss.confidence_target, config.optim.trainable == "confidence"
    weights, augment = config.loss, config.augment
    rollout = dict(max_steps=config.rollout.max_steps, variant=kind, d_max=weights.d_max,
                   teacher=config.rollout.teacher, buckets=config.runtime.forward_buckets,
                   action=ActionLoss(weights.first_step_weight, weights.branch_weight))
    parts = []
    if config.rollout.recipe in ("teacher_forced", "duet"):
        parts.append((teacher_forced(policy, episodes, graphs, batched=config.runtime.batched_forward, cache=cache,
                                     mirror=mirrored(episodes, seed, augment.mirror_prob),
                                     blind=blind_starts(episodes, seed, augment.first_view_dropout), **rollout), 1.0))
    if config.rollout.recipe == "on_policy":
        parts.append((sampled(policy, episodes, graphs, seed=seed, greedy=True, head_only=head_only, **rollout), 1.0))
    if config.rollout.recipe in ("duet", "on_policy"):
        parts.append((sampled(policy, episodes, graphs, seed=seed, head_only=head_only, **rollout),
                      config.rollout.sample_weight))
    weighted_steps = torch.tensor([float(sum(w * p.steps for p, w in parts))])
    if world > 1:
        torch.distributed.all_reduce(weighted_steps)
    denominator = float(weighted_steps) / world
    ce = sum(w * p.ce for p, w in parts) / denominator
    conf = sum(w * p.conf for p, w in parts) / denominator
    # Only the confidence head learns under ``head_only``: the action loss has no gradient to give it.
    loss = conf if head_only else weights.action_weight * ce + (1 - weights.action_weight) * conf
    first = parts[0][0]
    stats = {"loss": loss.item(), "ce": ce.item(), "confidence_loss": conf.item(),
             "accuracy": first.correct / max(first.steps, 1), "steps": first.steps}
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
