"""Any policy wrapped by the StratXplore recovery module: exploit while some candidate is confident, explore to
the best frontier when none is."""

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path

from ..data.errors import DataError
from ..data.fields import coerce
from ..data.io import read_beside, read_provenance, settings_file, write_beside
from ..env.batch import Observation
from ..features.knowledge import visited_knowledge
from ..features.provider import ObjectObservations
from ..recovery import Decision, RecoveryConfig, RecoveryModule, Relocation, RelocationConfig, StepInput
from ..recovery.learned_switch import LearnedSwitch
from ..recovery.relocation import NAMES as RELOCATED_FIELDS
from .policy import Policy


@dataclass
class EpisodeLog:
    explorations: int = 0
    decisions: list[Decision] = field(default_factory=list)  # the steps where the switch fired
    steps: list[int] = field(default_factory=list)  # ... their step numbers

    def record(self, top: int = 8) -> list[dict]:
        """The explorations as JSON (``run`` adds them to each trajectory as ``"recovery"``; ``show`` draws them):
        step, target, the route walked, and the best ``top`` frontiers weighed with their scores."""
        return [{"step": t, "target": d.selection.target, "route": d.route,
                 "frontiers": [{"node": f.node, "score": round(f.score, 4), "action": round(f.action, 4),
                                "recency": round(f.recency, 4), "novelty": round(f.novelty, 4),
                                "alignment": round(f.alignment, 4)} for f in d.selection.ranked[:top]]}
                for t, d in zip(self.steps, self.decisions)]


class RecoveryAgent:
    """``relocation``: what the agent does once it finds it was moved (not the paper's; the default does nothing).
    ``frontier_oracle`` (for upper bounds in studies): given an episode's first observation, a function that names
    the target among the candidate frontiers, instead of the scores. ``learned``: the model of the learned switch
    (``RecoveryConfig.switch="learned"``); ``record``: each module keeps the learned switch's features of every
    step (to fit one)."""

    episode_fields = ("modules", "logs", "free_actions", "expected")  # per instr_id (``agents.base.save_episode``)

    def __init__(self, policy: Policy, observations: ObjectObservations, config: RecoveryConfig = RecoveryConfig(),
                 frontier_oracle: Callable[[Observation], Callable[[list[str]], str]] | None = None,
                 relocation: RelocationConfig = RelocationConfig(), learned: LearnedSwitch | None = None,
                 record: bool = False):
        self.policy, self.obs, self.config, self.relocation = policy, observations, config, relocation
        self.frontier_oracle, self.learned, self.record = frontier_oracle, learned, record
        self.name = f"{policy.name}+recovery"
        self.modules: dict[str, RecoveryModule | Relocation] = {}
        self.logs: dict[str, EpisodeLog] = {}
        # Actions not charged to the episode's move budget (``RecoveryConfig.free_routes``); the runner reads it.
        self.free_actions: dict[str, int] = {}
        # Where each episode's last move should have taken it: standing elsewhere, it was relocated.
        self.expected: dict[str, str | None] = {}

    def reset(self, observations: Sequence[Observation]) -> None:
        self.policy.reset(observations)
        for o in observations:
            entities = self.obs.entities(o.episode.instruction)[1]
            oracle = self.frontier_oracle(o) if self.frontier_oracle else None
            module = RecoveryModule(entities, self.obs.dim, self.config, oracle, len(o.episode.instruction.split()),
                                    self.learned, self.record)
            self.modules[o.instr_id] = Relocation(module, self.relocation) if self.relocation.acts else module
            self.logs[o.instr_id] = EpisodeLog()
            self.free_actions[o.instr_id] = 0
            self.expected[o.instr_id] = None

    def module(self, instr_id: str) -> RecoveryModule:
        """The paper's module of an episode (inside its relocation wrapper, where there is one)."""
        module = self.modules[instr_id]
        return module.module if isinstance(module, Relocation) else module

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
                knowledge=visited_knowledge(knowledge, views), candidate_knowledge=knowledge[views],
                frontier_scores=out.node_scores, stop_probability=out.stop_probability,
                expected=self.expected[o.instr_id], candidate_points=[c.point for c in o.candidates]))
            if decision.stop:
                actions.append(None)
            elif decision.returns:  # on its way back after a relocation
                actions.append(decision.route)
            elif decision.explore:
                log = self.logs[o.instr_id]
                log.explorations += 1
                log.decisions.append(decision)
                log.steps.append(o.step)
                self.free_actions[o.instr_id] += self.config.free_routes
                actions.append(decision.route)
            else:
                actions.append(out.action(o))
            action = actions[-1]
            self.expected[o.instr_id] = action if action is None or isinstance(action, str) else action[-1]
        return actions


# The switch settings chosen for a checkpoint live in its settings file, section ``recovery`` (``study calibrate``;
# ``study switch`` for the learned one, whose model is the section ``switch``), as RecoveryConfig fields and, for
# what it does once relocated, RelocationConfig's with their prefix (``relocated_``): those are chosen on kidnaps
# (``study relocation``), not by the calibration.
CONFIG_FIELDS = ("switch", "confidence_threshold", "gain_threshold", "switch_candidates", "max_explorations",
                 "cooldown", "free_routes", "frontier_choice", "frontier_weights", "stop_threshold")
SWITCH_FIELDS = (*CONFIG_FIELDS, *RELOCATED_FIELDS)


def switch_settings(config: RecoveryConfig, relocation: RelocationConfig) -> dict:
    """The switch as it is saved: ``config``'s switch fields, then ``relocation``'s."""
    return {**{name: getattr(config, name) for name in CONFIG_FIELDS}, **relocation.names()}


def switch_value(name: str, value):
    """``value`` of the switch setting ``name`` as its config holds it (a whole number given for a float is a
    float), checked as that config checks it: ValueError naming the setting where it is wrong."""
    if name in RELOCATED_FIELDS:
        field = name.removeprefix("relocated_")
        value = coerce(RelocationConfig, field, value)
        RelocationConfig(**{field: value})
    else:
        value = coerce(RecoveryConfig, name, value)
        RecoveryConfig(**{name: value})
    return value


def split_settings(settings: dict) -> tuple[dict, RelocationConfig]:
    """Saved (or given) switch settings as (RecoveryConfig fields, the RelocationConfig)."""
    return ({k: v for k, v in settings.items() if k not in RELOCATED_FIELDS}, RelocationConfig.named(settings))


def save_recovery_settings(checkpoint: str | os.PathLike, config: RecoveryConfig,
                           relocation: RelocationConfig = RelocationConfig(), **provenance) -> Path:
    """Write the switch (``switch_settings``) beside ``checkpoint`` (atomically), with how it was chosen."""
    return write_beside(checkpoint, "recovery", switch_settings(config, relocation), **provenance)


def relocation_provenance(checkpoint: str | os.PathLike) -> dict:
    """How the saved settings after a relocation were chosen (``relocated_*`` entries of the section's provenance),
    for a study that saves the switch again and leaves those settings as they are."""
    return {k: v for k, v in read_provenance(checkpoint, "recovery").items() if k.startswith("relocated_")}


def load_recovery_settings(checkpoint: str | os.PathLike | None) -> dict:
    """The saved switch settings of ``checkpoint``, RecoveryConfig fields and ``relocated_*`` ones ({} when none
    were saved), each checked as its config checks it."""
    settings = read_beside(checkpoint, "recovery")
    unknown = set(settings) - {f.name for f in fields(RecoveryConfig)} - set(RELOCATED_FIELDS)
    if unknown:
        raise DataError(str(settings_file(checkpoint, "recovery")), "recovery",
                        f"unknown RecoveryConfig fields {sorted(unknown)}")
    try:
        own, _ = split_settings(settings)  # the RelocationConfig checks its own
        replace(RecoveryConfig(), **own)  # validated as a config would be
    except (ValueError, TypeError) as err:
        raise DataError(str(settings_file(checkpoint, "recovery")), "recovery",
                        f"not a recovery settings file ({err})") from None
    return settings
