"""Greedy rollouts of a policy that keep what each step looked like: where the agent stood, whether it was on
course, what the policy scored. The planner and confidence studies read these."""

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from ..agents.policy import Policy
from ..data.r2r import Episode
from ..env.batch import BatchEnv
from ..env.graph import NavGraph
from ..env.tasks import fixed_sample, load_task
from ..recovery.targets import off_course, remaining_reference


@dataclass(frozen=True)
class Step:
    instr_id: str
    step: int  # actions taken before this decision
    to_remaining: float  # geodesic metres to the nearest reference node not yet passed
    max_confidence: float  # the largest S_conf over the candidates (nan with no candidate)
    stopped: bool  # the policy stopped here

    @property
    def off_course(self) -> bool:
        return off_course(self.to_remaining)


def split_sample(source, graphs, split: str, n: int | None) -> list[Episode]:
    """A split's episodes, or the fixed random sample of ``n`` of them the trainer validates on."""
    return fixed_sample(load_task("r2r", split, source, graphs), n)


def greedy_decisions(policy: Policy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], max_steps: int = 15,
                     batch_size: int = 64, progress: bool = True):
    """Yield (observation, the policy's output, the reference path's node indices, the part not yet passed) at every
    decision of the policy acting greedily (as ``PolicyAgent``) on ``episodes``."""
    env = BatchEnv(graphs)
    for start in tqdm(range(0, len(episodes), batch_size), desc="rollouts", unit="batch", disable=not progress):
        obs = env.reset(episodes[start:start + batch_size])
        policy.reset(obs)
        refs = {o.instr_id: [graphs[o.scan].node(v) for v in o.episode.path] for o in obs}
        visited: dict[str, set[int]] = {o.instr_id: set() for o in obs}
        for _ in range(max_steps):
            if env.done:
                break
            actions = []
            for o, p in zip(obs, policy.evaluate(obs)):
                if o.done:
                    actions.append(None)
                    continue
                visited[o.instr_id].add(o.node)
                yield o, p, refs[o.instr_id], remaining_reference(refs[o.instr_id], visited[o.instr_id])
                actions.append(p.action(o))
            obs = env.step(actions)


def greedy_steps(policy: Policy, episodes: Sequence[Episode], graphs: Mapping[str, NavGraph], max_steps: int = 15,
                 batch_size: int = 64, progress: bool = True) -> list[Step]:
    """Every decision of the policy acting greedily (as ``PolicyAgent``) on ``episodes``."""
    out: list[Step] = []
    for o, p, _, remaining in greedy_decisions(policy, episodes, graphs, max_steps, batch_size, progress):
        conf = float(np.max(p.confidences)) if len(p.confidences) else float("nan")
        to_remaining = float(graphs[o.scan].distances[o.node, remaining].min())
        out.append(Step(o.instr_id, o.step, to_remaining, conf, p.action(o) is None))
    return out
