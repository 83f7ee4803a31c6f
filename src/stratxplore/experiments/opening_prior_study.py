"""The opening prior's BETA (``agents/compass.py``; not the paper's) chosen for a checkpoint: at the first step each
candidate's probability is multiplied by exp(BETA cos(its heading - the heading the instruction's opening names)).
BETA is chosen on the selection split by first-step accuracy of the teacher-forced rollout (the first of equals,
so the smallest), val_unseen is reported, and the choice is saved in the checkpoint's settings file (section
``policy``), where every command that runs the planner reads it."""

from collections.abc import Mapping, Sequence

from ..agents.neural import NeuralPolicy
from ..data.r2r import Episode
from ..env.graph import NavGraph
from .planner_study import teacher_forced_states


def first_step_accuracy(policy: NeuralPolicy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph],
                        beta: float, progress: bool = True) -> float:
    """The share of first decisions where the planner's best node, under prior ``beta``, is the teacher's."""
    policy.check_opening_prior(beta)
    before, policy.opening_prior = policy.opening_prior, beta
    try:
        states = teacher_forced_states(policy, episodes, graphs, max_steps=1, progress=progress)
    finally:
        policy.opening_prior = before
    return round(sum(s["correct"] for s in states) / max(len(states), 1), 4)


def choose_opening_prior(policy: NeuralPolicy, selection: Sequence[Episode], unseen: Sequence[Episode],
                         graphs: Mapping[str, NavGraph], betas: Sequence[float], selection_name: str,
                         progress: bool = True) -> dict:
    """First-step accuracy at each BETA on both splits; the chosen BETA is the selection split's best."""
    grid = [{"beta": beta, selection_name: first_step_accuracy(policy, selection, graphs, beta, progress),
             "val_unseen": first_step_accuracy(policy, unseen, graphs, beta, progress)} for beta in sorted(betas)]
    best = max(row[selection_name] for row in grid)
    chosen = next(row["beta"] for row in grid if row[selection_name] == best)
    return {"grid": grid, "chosen": chosen, "chosen_on": selection_name, "reported_on": "val_unseen",
            "episodes": {selection_name: len(selection), "val_unseen": len(unseen)},
            "by": "first-step accuracy (teacher-forced), the smallest of equals"}


def opening_prior_markdown(result: Mapping) -> str:
    split = result["chosen_on"]
    lines = [f"The opening prior's BETA, chosen on {split} ({result['episodes'][split]} episodes) by "
             f"{result['by']}: {result['chosen']}; val_unseen ({result['episodes']['val_unseen']}) reported.", "",
             f"| BETA | {split} first step | val_unseen first step |", "|---:|---:|---:|"]
    lines += [f"| {row['beta']}{' (chosen)' if row['beta'] == result['chosen'] else ''} | {row[split]} | "
              f"{row['val_unseen']} |" for row in result["grid"]]
    return "\n".join(lines)
