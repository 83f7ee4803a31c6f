"""What the neural planner has learned, state by state: teacher-forced step accuracy, by where the right next node
lies (ahead, to the side, behind the agent), at the first step (also by the move the instruction's opening words
name, and by whether the view toward the right move holds an object), the left/right swap test, and when it
stops. Two references for the first step: each branch alone (its own scores' best, the global branch over the
map, the local one over stop and the candidates), and a compass that reads only the opening's turn (the
candidate nearest the direction it names).

The swap test: in teacher-forced states whose right node lies to the side and whose instruction says "left" or
"right", swap the two words; a planner that reads them gives the right node less probability afterwards.
"""

import math
from collections import Counter
from collections.abc import Mapping, Sequence

import torch
from tqdm import tqdm

from ..agents.compass import COMPASS, OPENINGS, compass_choice, opening
from ..agents.mirror import SIDES, padded_text, swap_left_right
from ..agents.neural import MAX_TEXT, NeuralPolicy
from ..data.r2r import Episode
from ..env.batch import BatchEnv
from ..env.graph import NavGraph
from ..train.first_view_dropout import hide_first_views
from ..train.imitation import first_hop_slots
from ..train.teacher import teacher_targets
from .step_log import Step, greedy_steps, split_sample


def direction(cos_h: float, sin_h: float) -> str:
    """Where a node lies by its heading relative to the agent: within 45 degrees ahead, behind, else to the side."""
    h = abs(math.atan2(sin_h, cos_h))
    return "ahead" if h <= math.pi / 4 else "behind" if h >= 3 * math.pi / 4 else "side"


def teacher_forced_states(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                          max_steps: int = 15, batch_size: int = 32, progress: bool = True) -> list[dict]:
    """Every state of teacher-forced rollouts: the step, where the teacher's node lies ("stop" at the goal),
    whether the planner's best node is the teacher's (at the first step also with the views hidden, as
    first-view dropout trains it, and by the mean of both passes' probabilities), and for the swap test the
    teacher node's probability with the instruction as written and with left and right swapped (None where the
    test does not apply)."""
    model, env, states = policy.model, BatchEnv(graphs), []
    model.eval()
    for start in tqdm(range(0, len(episodes), batch_size), desc="teacher-forced", unit="batch", disable=not progress):
        obs = env.reset(episodes[start:start + batch_size])
        policy.reset(obs)
        for _ in range(max_steps):
            active = [o for o in obs if not o.done]
            if not active:
                break
            with torch.no_grad():
                batch = policy.inputs(active)
                out = policy.forward(batch, [o.episode.instruction for o in active])
                probs = torch.softmax(out["logits"].float(), -1).cpu()
                hidden = _probabilities_without_views(policy, batch, active) if active[0].step == 0 else None
            target = teacher_targets(policy, active, batch, graphs)
            pose = batch["node_pose"].cpu()
            branch = branch_choices(out)
            slot = first_hop_slots(batch, target).tolist()
            angle = batch["local_angle"].cpu()
            rows = []
            for i, (o, k) in enumerate(zip(active, target.tolist())):
                where = "stop" if k == 0 else direction(float(pose[i, k, 0]), float(pose[i, k, 1]))
                swappable = where == "side" and SIDES.search(o.episode.instruction) is not None
                named = opening(o.episode.instruction)
                compass = (None if named not in COMPASS or o.step > 0 or k == 0 else
                           compass_choice(angle[i, 1:1 + len(o.candidates)], COMPASS[named]) == slot[i])
                states.append({"step": o.step, "direction": where, "correct": int(probs[i].argmax()) == k,
                               "p_target": float(probs[i, k]), "p_swapped": None, "opening": named,
                               "target_view_objects": target_view_objects(policy, o, k),
                               "global_correct": branch["global"][i] == k,
                               "local_correct": branch["local"][i] == slot[i], "compass_correct": compass,
                               "blind_correct": None if hidden is None else int(hidden[i].argmax()) == k,
                               "averaged_correct": (None if hidden is None
                                                    else int((probs[i] + hidden[i]).argmax()) == k)})
                if swappable:
                    rows.append((i, len(states) - 1, k))
            if rows:
                with torch.no_grad():
                    p_swapped = _swapped_probabilities(policy, batch, [active[i] for i, _, _ in rows],
                                                       [i for i, _, _ in rows])
                for (_, s, k), p in zip(rows, p_swapped):
                    states[s]["p_swapped"] = float(p[k])
            actions = {o.instr_id: policy.maps[o.instr_id].action(o.viewpoint, k)
                       for o, k in zip(active, target.tolist())}
            obs = env.step([actions.get(o.instr_id) for o in obs])
    return states


def branch_choices(out: dict) -> dict[str, list[int]]:
    """Each branch's own best choice per row: the global branch's node (0 = stop) among the allowed ones, the local
    branch's slot (0 = stop, else candidate slot c + 1)."""
    return {name: out[f"{name}_logits"].float().argmax(-1).tolist() for name in ("global", "local")}


def target_view_objects(policy: NeuralPolicy, o, k: int) -> bool | None:
    """Whether the view toward the teacher's node ``k`` holds an object in the features the planner reads (their
    coverage channel is above 0), where that node is a neighbour; None for a stop, a node farther away, or features
    without coverage."""
    if k == 0 or not policy.coverage:
        return None
    graph = policy.graphs[o.scan]
    here, there = graph.node(o.viewpoint), graph.node(policy.maps[o.instr_id].nodes[k - 1])
    hop = next((h for h in graph.hops[here] if h.target == there), None)
    return None if hop is None else bool(policy.views(o.scan, o.viewpoint)[hop.view, -1] > 0)


def _probabilities_without_views(policy: NeuralPolicy, batch: dict, observations) -> torch.Tensor:
    """(B, N) the planner's probabilities at a first decision with every view and node feature hidden."""
    out = policy.forward(hide_first_views(batch), [o.episode.instruction for o in observations])
    return torch.softmax(out["logits"].float(), -1).cpu()


def _swapped_probabilities(policy: NeuralPolicy, batch: dict, observations, rows: list[int]) -> torch.Tensor:
    swapped = [swap_left_right(o.episode.instruction) for o in observations]
    text, mask = padded_text([policy.tokenizer.encode(t, MAX_TEXT) for t in swapped])
    sub = {**{k: v[rows] for k, v in batch.items()}, "text_ids": text, "text_mask": mask}
    sub = {k: v.to(policy.device) for k, v in sub.items()}
    return torch.softmax(policy.forward(sub, swapped)["logits"].float(), -1).cpu()


def _by_opening(first: list[dict]) -> dict:
    """First-step accuracy by the instruction's opening, beside the compass's where the opening names a turn."""
    result = {}
    for name in [*(n for n, _ in OPENINGS), "other"]:
        opened = [s for s in first if s["opening"] == name]
        compass = [s["compass_correct"] for s in opened if s["compass_correct"] is not None]
        result[name] = {**_accuracy(opened), "compass": _share(compass),
                        "without_views": _share([s["blind_correct"] for s in opened])}
    return result


def _share(flags: list[bool]) -> float | None:
    return round(sum(flags) / len(flags), 4) if flags else None


def _accuracy(states: list[dict]) -> dict:
    return {"states": len(states), "accuracy": _share([s["correct"] for s in states])}


def planner_study(split_states: list[dict], train_states: list[dict], steps: list[Step], split: str) -> dict:
    """The figures of one split from its teacher-forced states, a train sample's, and greedy rollouts' steps."""
    swap = [s for s in split_states if s["p_swapped"] is not None]
    moved = sum(s["p_swapped"] < s["p_target"] for s in swap)
    stops = Counter()
    last: dict[str, Step] = {}
    for s in steps:
        last[s.instr_id] = s
    for s in last.values():  # decisions taken by the end: the stop's step + 1, or the limit
        stops[s.step + 1] += 1
    by_step: dict[int, list[bool]] = {}
    for s in steps:
        by_step.setdefault(s.step, []).append(s.stopped)
    first = [s for s in split_states if s["step"] == 0]
    return {
        # On train itself the split is the train sample.
        "teacher_forced_accuracy": {"train": _accuracy(split_states if split == "train" else train_states),
                                    split: _accuracy(split_states)},
        "by_direction": {d: _accuracy([s for s in split_states if s["direction"] == d])
                         for d in ("ahead", "side", "behind", "stop")},
        "first_step": _accuracy(first),
        "first_step_by_branch": {name: _share([s[f"{name}_correct"] for s in first]) for name in ("global", "local")},
        "first_step_without_views": _share([s["blind_correct"] for s in first]),
        # The mean of the planner's probabilities with the views and with them hidden.
        "first_step_averaged": _share([s["averaged_correct"] for s in first]),
        "first_step_by_opening": _by_opening(first),
        # The annotations list objects within about 3 m of a viewpoint: a view can be empty though a camera would
        # see a room beyond; where the right move's view is empty only geometry tells it apart.
        "first_step_by_view": {name: _accuracy([s for s in first if s["target_view_objects"] is seen])
                               for name, seen in (("objects", True), ("empty", False))},
        "first_moves_behind": round(sum(s["direction"] == "behind" for s in first) / max(1, len(first)), 4),
        "left_right_swap": {"states": len(swap), "moved_the_right_way": round(moved / len(swap), 4) if swap else None},
        "decisions_per_episode": dict(sorted(stops.items())),
        "stop_probability_by_step": {k: round(sum(v) / len(v), 4) for k, v in sorted(by_step.items())},
    }


def planner_summary(result: dict, split: str) -> str:
    tf, swap, branch = result["teacher_forced_accuracy"], result["left_right_swap"], result["first_step_by_branch"]
    sample = "" if split == "train" else f"train {tf['train']['accuracy']} ({tf['train']['states']} states), "
    lines = [f"## Planner on {split}", "",
             f"teacher-forced step accuracy: {sample}{split} {tf[split]['accuracy']} ({tf[split]['states']} states)",
             f"first step: {result['first_step']['accuracy']} ({100 * result['first_moves_behind']:.1f}% of first "
             f"right moves lie behind); each branch alone: global {branch['global']}, local {branch['local']}; "
             f"with every view hidden: {result['first_step_without_views']}, both averaged: "
             f"{result['first_step_averaged']}",
             f"left/right swap lowers the right node's probability in {swap['moved_the_right_way']} of "
             f"{swap['states']} sideways states", "",
             "| right next node | states | accuracy |", "|---|---|---|"]
    lines += [f"| {d} | {v['states']} | {v['accuracy']} |" for d, v in result["by_direction"].items()]
    lines += ["", "| the instruction opens with | first steps | accuracy | views hidden | compass (the candidate "
              "nearest the turn it names) |", "|---|---|---|---|---|"]
    lines += [f"| {d} | {v['states']} | {v['accuracy']} | {v['without_views']} | "
              f"{'' if v['compass'] is None else v['compass']} |" for d, v in result["first_step_by_opening"].items()]
    lines += ["", "| the view toward the right first move | first steps | accuracy |", "|---|---|---|"]
    lines += [f"| {'holds an object' if d == 'objects' else 'holds none'} | {v['states']} | "
              f"{v['accuracy']} |" for d, v in result["first_step_by_view"].items()]
    lines += ["", "| decisions | " + " | ".join(map(str, result["decisions_per_episode"])) + " |",
              "|---" * (1 + len(result["decisions_per_episode"])) + "|",
              "| episodes | " + " | ".join(map(str, result["decisions_per_episode"].values())) + " |",
              "| P(stop) at that step | " + " | ".join(
                  str(result["stop_probability_by_step"].get(k - 1, "")) for k in result["decisions_per_episode"])
              + " |"]
    return "\n".join(lines)


def run_planner_study(policy: NeuralPolicy, split: str, source, graphs, episodes: int | None = None,
                      train_episodes: int = 200, max_steps: int = 15, progress: bool = True) -> dict:
    """The study of a planner on (a fixed sample of) a split and a train sample."""
    sample = split_sample(source, graphs, split, episodes)
    states = teacher_forced_states(policy, sample, graphs, max_steps, progress=progress)
    train = [] if split == "train" else teacher_forced_states(
        policy, split_sample(source, graphs, "train", train_episodes), graphs, max_steps, progress=progress)
    return planner_study(states, train, greedy_steps(policy, sample, graphs, max_steps, progress=progress), split)
