"""Every agent by name: ``make_agent("stratxplore", source, graphs, AgentOptions(checkpoint=...))``.

An ``AgentFactory`` builds several agents for one command and shares what they have in common (the object
observations, the heuristic's calibration, the loaded MiniLM), so ``compare`` loads each once.
"""

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from ..data.errors import DataError
from ..data.fields import check_fields, check_ranges
from ..data.source import DataSource
from ..env.graph import GraphStore
from ..features.provider import ObjectObservations
from ..recovery import RecoveryConfig, RelocationConfig
from .base import Agent

AGENTS = ("random", "shortest", "heuristic", "heuristic+recovery", "neural", "stratxplore")
NEEDS_CHECKPOINT = ("neural", "stratxplore")


@dataclass(frozen=True)
class PlannerOptions:
    """How the trained planner acts at inference, beyond its weights (each measured in docs/training.md)."""

    # DUET's end: an episode that reaches its move budget ends at its most stop-worthy visited node.
    stop_at_best: bool = False
    mirror_ensemble: bool = False  # each step averaged over it and its left-right reflection (a second pass)
    # beta of the first-step prior toward the opening's turn (agents.compass); None: the one saved beside the
    # checkpoint (``agents.neural.load_policy_settings``), else 0
    opening_prior: float | None = None

    def __post_init__(self):
        check_fields(self)
        check_ranges(self, at_least_0=("opening_prior",))


@dataclass(frozen=True)
class AgentOptions:
    seed: int = 0  # the random walk's, and the heuristic calibration's sample
    embedding: str = "minilm"  # object and landmark embedding of the heuristic and the recovery module
    checkpoint: str | os.PathLike | None = None  # the trained planner of neural and stratxplore
    features: str | os.PathLike | None = None  # an HDF5 store of (36, D) view features for the planner
    device: str = "cpu"
    planner: PlannerOptions = PlannerOptions()
    max_steps: int = 15  # the move budget the agents run under (the planner's ``stop_at_best`` reads it)
    recovery: bool = False  # wrap the heuristic's policy with recovery (as "heuristic+recovery")
    recovery_config: RecoveryConfig = RecoveryConfig()  # the paper's, or RecoveryConfig.released()
    # The switch chosen for the agent: stratxplore's saved beside its checkpoint (``study calibrate``, ``switch``,
    # ``relocation``), heuristic+recovery's in ``HEURISTIC_SWITCH[dataset]``; False: the paper's switch. ``switch``
    # overrides both.
    chosen_switch: bool = True
    dataset: str = "r2r"  # the task the agents run on (the heuristic's chosen switch is the task's)
    # Switch settings given for this run (RecoveryConfig fields, and ``relocated_*`` RelocationConfig ones).
    switch: Mapping[str, object] = field(default_factory=dict)


class AgentFactory:
    def __init__(self, source: DataSource, graphs: GraphStore, options: AgentOptions = AgentOptions()):
        self.source, self.graphs, self.options = source, graphs, options
        self._observations: dict[str, ObjectObservations] = {}
        self._calibration = None

    def observations(self, embedding: str | None = None) -> ObjectObservations:
        from ..features.embeddings import make_embedder

        embedding = embedding or self.options.embedding
        if embedding not in self._observations:
            self._observations[embedding] = ObjectObservations(self.source, make_embedder(embedding))
        return self._observations[embedding]

    def heuristic_config(self):
        """The landmark policy's confidence, calibrated on R2R's released train (once per factory): a training-free
        baseline's five weights, fit before the selection split existed and kept as they were, held-out houses
        included, so that its tables stay as committed; its choices are made on val_seen (``study calibrate``
        refuses heldout for it)."""
        from ..data.r2r import episodes, load_released, r2r_file
        from .heuristic import calibrate

        if self._calibration is None:
            train = episodes(load_released(self.source, r2r_file("train")))
            self._calibration = calibrate(self.observations(), train, self.graphs, seed=self.options.seed)
        return self._calibration

    def make(self, name: str) -> Agent:
        from .policy import PolicyAgent
        from .random_walk import RandomWalkAgent, RandomWalkConfig
        from .recovery_agent import RecoveryAgent
        from .shortest import ShortestPathAgent

        opts = self.options
        if name not in AGENTS:
            raise DataError("agent", name, f"unknown agent (known: {', '.join(AGENTS)})")
        if name == "random":
            return RandomWalkAgent(RandomWalkConfig(seed=opts.seed))
        if name == "shortest":
            return ShortestPathAgent(self.graphs)
        if name in NEEDS_CHECKPOINT:
            policy = self.neural_policy()
            if name == "neural":
                return PolicyAgent(policy)
            config = self.recovery_config("neural")
            agent = RecoveryAgent(policy, policy.observations, config, relocation=self.relocation_config("neural"),
                                  learned=self.learned_switch() if config.switch == "learned" else None)
            agent.name = "stratxplore"  # the paper's agent: the neural planner wrapped by recovery
            return agent
        from .heuristic import LandmarkPolicy

        policy = LandmarkPolicy(self.observations(), self.heuristic_config())
        if name == "heuristic+recovery" or opts.recovery:
            return RecoveryAgent(policy, self.observations(), self.recovery_config("heuristic"),
                                 relocation=self.relocation_config("heuristic"))
        return PolicyAgent(policy)

    def recovery_config(self, policy: str | None) -> RecoveryConfig:
        """The base config, then the switch chosen for ``policy`` ("neural": the settings saved beside
        the checkpoint; "heuristic": ``HEURISTIC_SWITCH`` of the task; None: none), then the overrides."""
        return replace(self.options.recovery_config, **self._switch(policy)[0])

    def learned_recovery_config(self) -> RecoveryConfig:
        """What the neural planner's learned switch runs with: as ``--switch switch=learned`` gives it (the saved
        settings, the learned switch's own where the paper's switch is the one saved), then the overrides."""
        return replace(self.options.recovery_config, **self._switch("neural", learned=True)[0])

    def relocation_config(self, policy: str | None) -> RelocationConfig:
        """What the agent of ``policy`` does once relocated: as chosen for it (as ``recovery_config``), then the
        overrides."""
        return self._switch(policy)[1]

    def _switch(self, policy: str | None, learned: bool = False) -> tuple[dict, RelocationConfig]:
        from ..recovery.learned_switch import load_operating_point
        from .heuristic import HEURISTIC_SWITCH
        from .recovery_agent import load_recovery_settings, split_settings

        opts = self.options
        if policy not in ("neural", "heuristic", None):
            raise ValueError(f"no chosen switch for the policy {policy!r} (known: neural, heuristic)")
        settings = {}
        if opts.chosen_switch and policy == "neural":
            settings = load_recovery_settings(opts.checkpoint)
            learned = learned or opts.switch.get("switch") == "learned"
            if learned and settings.get("switch") != "learned":
                # The paper's switch won, and the learned one was kept beside it with the settings it was chosen at.
                settings = {**settings, **load_operating_point(opts.checkpoint), "switch": "learned"}
        elif opts.chosen_switch and policy == "heuristic":
            settings = HEURISTIC_SWITCH[opts.dataset]
        return split_settings({**settings, **opts.switch, **({"switch": "learned"} if learned else {})})

    def learned_switch(self):
        """The learned switch saved beside the checkpoint (``switch="learned"``), checked when read."""
        from ..data.io import settings_path
        from ..recovery.learned_switch import load_learned_switch

        model = load_learned_switch(self.options.checkpoint)
        if model is None:
            raise DataError(str(settings_path(self.options.checkpoint)), "switch", "switch=learned, but no learned "
                            "switch was saved beside the checkpoint (`stratxplore study switch` fits one)")
        return model

    def neural_policy(self):
        from .neural import NeuralPolicy

        planner = self.options.planner
        if self.options.checkpoint is None:
            raise DataError("agent", None, "the neural and stratxplore agents need a checkpoint (--checkpoint)")
        return NeuralPolicy.from_checkpoint(Path(self.options.checkpoint), self.source, self.graphs,
                                            observations=self.observations, features=self.options.features,
                                            device=self.options.device, step_limit=self.options.max_steps
                                            if planner.stop_at_best else None,
                                            mirror_ensemble=planner.mirror_ensemble,
                                            opening_prior=planner.opening_prior)


def make_agent(name: str, source: DataSource, graphs: GraphStore, options: AgentOptions = AgentOptions()) -> Agent:
    """One agent by name (see ``AGENTS``); use an ``AgentFactory`` to build several that share their inputs."""
    return AgentFactory(source, graphs, options).make(name)
