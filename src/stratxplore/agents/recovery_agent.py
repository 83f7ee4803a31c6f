"""Any policy wrapped by the StratXplore recovery module: exploit while some candidate is confident, explore to
the best frontier when none is."""

from collections.abc import Sequence
from dataclasses import dataclass, field

from ..env.batch import Observation
from ..features.knowledge import visited_knowledge
from ..features.provider import ObjectObservations
from ..recovery import Decision, RecoveryConfig, RecoveryModule, StepInput
from .policy import Policy


@dataclass
class EpisodeLog:
    explorations: int = 0
    decisions: list[Decision] = field(default_factory=list)  # the steps where the switch fired


class RecoveryAgent:
    def __init__(self, policy: Policy, observations: ObjectObservations, config: RecoveryConfig = RecoveryConfig()):
        self.policy, self.obs, self.config = policy, observations, config
        self.name = f"{policy.name}+recovery"
        self.modules: dict[str, RecoveryModule] = {}
        self.logs: dict[str, EpisodeLog] = {}

    def reset(self, observations: Sequence[Observation]) -> None:
        self.policy.reset(observations)
        for o in observations:
            entities = self.obs.entities(o.episode.instruction)[1]
            self.modules[o.instr_id] = RecoveryModule(entities, self.obs.dim, self.config)
            self.logs[o.instr_id] = EpisodeLog()

    def act(self, observations: Sequence[Observation]) -> list:
        outputs = self.policy.evaluate(observations)
        actions = []
        for o, out in zip(observations, outputs):
            if o.done or out.stop or not o.candidates:
                actions.append(None)
                continue
            knowledge = self.obs.knowledge(o.scan, o.viewpoint)
            views = [c.view_index for c in o.candidates]
            decision = self.modules[o.instr_id].step(StepInput(
                node=o.viewpoint, candidates=[c.viewpoint_id for c in o.candidates],
                action_scores=out.action_scores, confidences=out.confidences,
                lengths=[c.rel_distance for c in o.candidates],
                knowledge=visited_knowledge(knowledge, views), candidate_knowledge=knowledge[views]))
            if decision.explore:
                log = self.logs[o.instr_id]
                log.explorations += 1
                log.decisions.append(decision)
                actions.append(decision.route)
            else:
                actions.append(out.action(o))
        return actions
