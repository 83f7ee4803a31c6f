"""Every study that writes a table, registered by name (``experiments.study``): the paper's tables (``r2r``,
``r4r``, ``kidnap``), recovery around the heuristic (``recovery``), the switch's calibration (``calibrate``) and
what it does once kidnapped (``relocation``), the bounds of recovery (``ablations``), and what the planner and its
confidence do (``planner``, ``confidence``).

Each class holds its options and turns them into calls of the module that does the work; ``docs/studies.md`` says
what each measures.
"""

from dataclasses import asdict, dataclass, replace
from typing import Literal

from ..data.fields import check_fields, check_ranges
from ..env.tasks import STEP_LIMIT, fixed_sample, load_task
from .study import Context, Study, option, register

ValSplit = Literal["heldout", "val_seen", "val_unseen"]
Split = Literal["train", "heldout", "val_seen", "val_unseen"]
Dataset = Literal["r2r", "r4r"]
Selection = Literal["heldout", "val_seen"]
SELECTION_HELP = ("the split every choice is made on: heldout (train's held-out houses, in no training set) or "
                  "val_seen (train's houses; it stands in for a checkpoint trained on the held-out ones)")
Compared = Literal["random", "shortest", "heuristic", "heuristic+recovery", "neural", "stratxplore"]
Kidnapped = Literal["heuristic", "heuristic+recovery", "neural", "stratxplore"]
AblationGroup = Literal["switch", "scores", "choice", "gamma", "novelty gate", "S_act gate", "cap", "switch options",
                        "score options", "variant"]  # ablations.GROUPS
STEP_HELP = "actions before an episode is stopped (default: the task's, 15 on R2R and 30 on R4R)"
SAMPLE_HELP = "a fixed random sample of each split (default: all of it)"
# ``--switch frontier_choice=learned`` (not adopted): the frontier scorer is fit on the explorations of a fixed sample
# of this many train instructions (checked on 300 selection ones), then the threshold is calibrated with it.
FRONTIER_TRAIN_EPISODES = 3000
R4R_SELECTION = 1000  # R4R heldout's episodes a choice is made on: a fixed sample, as R4R val_unseen's reported one


def _checked(study, at_least_1=(), at_least_0=(), fractions=()):
    check_fields(study)
    check_ranges(study, at_least_1=at_least_1, at_least_0=at_least_0, fractions=fractions)


def _steps(study) -> int:
    """The study's step limit: as given, else its task's."""
    return study.max_steps or STEP_LIMIT[getattr(study, "dataset", "r2r")]


@register
@dataclass(frozen=True)
class RecoveryStudy(Study):
    name = "recovery"
    help = "the heuristic policy with and without recovery (its chosen switch, or --switch's): metrics, switch " \
           "rate, helped/hurt"
    uses = ("heuristic", "switch")
    default_out = "results/recovery_study"

    splits: tuple[ValSplit, ...] = option(("val_seen", "val_unseen"), "the splits to run on")
    dataset: Dataset = option("r2r", "the task")
    max_steps: int | None = option(None, STEP_HELP)

    def __post_init__(self):
        _checked(self, at_least_1=("max_steps",))

    def run(self, context: Context) -> dict:
        from .recovery_study import recovery_study

        factory = context.factory
        observations, heuristic = factory.observations(), factory.heuristic_config()
        config = factory.recovery_config("heuristic")
        results = {split: recovery_study(load_task(self.dataset, split, context.source, context.graphs),
                                         context.graphs, observations, heuristic, config, _steps(self),
                                         progress=context.progress) for split in self.splits}
        return {"heuristic": heuristic.__dict__, "recovery": asdict(config), "results": results}

    def render(self, result: dict) -> str:
        from .recovery_study import study_markdown

        return study_markdown(result["results"])


@register
@dataclass(frozen=True)
class CalibrationStudy(Study):
    """The switch of a planner (``--checkpoint``) or of the heuristic, chosen on the selection split and reported
    on val_unseen; a planner's choice is saved beside its checkpoint."""

    name = "calibrate"
    help = "choose the recovery switch on the selection split (c_thresh on a grid; by SR, then SPL), report " \
           "val_unseen at it; " \
           "a planner's (--checkpoint) is saved beside its checkpoint for `run`, the heuristic's is checked " \
           "against HEURISTIC_SWITCH"

    # It chooses a switch from the paper's (with --switch's settings), never from one saved: no --paper-switch.
    reads_saved_switch = False

    dataset: Dataset = option("r2r", "the task")
    selection: Selection = option("heldout", SELECTION_HELP)
    thresholds: tuple[float, ...] | None = option(None, "the calibration grid (default: 0, 0.1, ..., 0.9)")
    stop_thresholds: tuple[float, ...] | None = option(
        None, "cross the grid with the stop rule (--switch stop_threshold=P, not the paper's) at each P given, and "
              "the rule off (default: the stop rule as --switch sets it, off unless set)", metavar="P")
    spl_tolerance: float | None = option(2.0, "choose only among thresholds whose selection SPL is at most X below "
                                              "the planner alone's (none: by SR alone)", metavar="X|none")
    first: int | None = option(None, "calibrate on the first N selection episodes only, and report the first N of "
                                     "val_unseen (a quick look; nothing is saved)", metavar="N")
    save: bool = option(True, "save a planner's switch chosen on the whole selection split beside its checkpoint "
                              "(--no-save: write the report only, a look at another frontier choice)")
    unseen_episodes: int | None = option(None, "report val_unseen on a fixed random sample of N episodes "
                                               "(default: all of it; R4R val_unseen has 45,234)", metavar="N")
    max_steps: int | None = option(None, STEP_HELP)

    def __post_init__(self):
        _checked(self, at_least_1=("first", "unseen_episodes", "max_steps"),
                 at_least_0=("spl_tolerance",))
        for name in ("thresholds", "stop_thresholds"):
            bad = [t for t in getattr(self, name) or () if not 0 <= t <= 1]
            if bad:
                raise ValueError(f"{name} must each be in [0, 1], got {bad[0]!r}")
        if self.stop_thresholds and self.agents.checkpoint is None:
            raise ValueError("stop_thresholds need a planner (--checkpoint): the stop rule reads its stop probability, "
                             "which the heuristic does not give")

    def out(self, given):
        if given is not None:
            return given
        from pathlib import Path

        if self.agents.checkpoint is not None:
            return Path("results/recovery_calibration")
        return Path("results/recovery_calibration_heuristic" + ("" if self.dataset == "r2r" else f"_{self.dataset}"))

    @property
    def saves(self) -> bool:
        """Whether a planner's calibration saves its choice beside the checkpoint: only when it was chosen on the
        whole selection split (not a quick look on ``first``), and not told ``save=False``."""
        return self.first is None and self.save

    def _episodes(self, context: Context):
        seen = _selection(self, context)[:self.first]
        unseen = fixed_sample(load_task(self.dataset, "val_unseen", context.source, context.graphs)[:self.first],
                              self.unseen_episodes)
        return seen, unseen

    def run(self, context: Context) -> dict:
        if self.agents.checkpoint is None:
            return self._heuristic(context)
        return self._planner(context)

    def _planner(self, context: Context) -> dict:
        from ..agents.recovery_agent import (
            load_recovery_settings,
            relocation_provenance,
            save_recovery_settings,
            split_settings,
            switch_settings,
        )
        from .recovery_study import CALIBRATION_GRID, calibrate_threshold, wrapped_run

        factory, graphs, steps = context.factory, context.graphs, _steps(self)
        policy = factory.neural_policy()
        # The paper's switch with the settings given, and the settings after a relocation saved beside the
        # checkpoint (chosen on kidnaps: ``study relocation``; no calibration episode is relocated).
        relocation = split_settings({**load_recovery_settings(self.agents.checkpoint), **self.agents.switch})[1]
        base = factory.recovery_config(None)
        seen, unseen = self._episodes(context)
        scorer = None
        if base.frontier_choice == "learned" and base.frontier_weights is None:
            base, scorer = self._fit_frontier(context, policy, base, seen)
        result = calibrate_threshold(policy, policy.observations, base, seen, graphs,
                                     self.thresholds or CALIBRATION_GRID, steps, progress=context.progress,
                                     spl_tolerance=self.spl_tolerance, stops=self.stop_thresholds or ())
        chosen = replace(base, confidence_threshold=result["chosen"], stop_threshold=result["chosen_stop"])
        if result["off"]:
            chosen = replace(chosen, switch_candidates="all")  # c_thresh 0 over every candidate never fires
        alone = replace(chosen, confidence_threshold=0.0, switch_candidates="all", stop_threshold=None)  # never fires
        report = [{"row": label, "confidence_threshold": config.confidence_threshold,
                   "stop_threshold": config.stop_threshold,
                   **wrapped_run(policy, policy.observations, config, unseen, graphs, steps,
                                 progress=context.progress)}
                  for label, config in (("the planner alone", alone), ("chosen", chosen))]
        result.update(dataset=self.dataset, chosen_on=self.selection, reported_on="val_unseen", report=report,
                      switch=switch_settings(chosen, relocation), checkpoint=str(self.agents.checkpoint),
                      episodes=self.first, unseen_episodes=len(unseen), max_steps=steps,
                      **({"frontier_scorer": scorer} if scorer else {}))
        if self.saves:
            saved = save_recovery_settings(self.agents.checkpoint, chosen, relocation, chosen_on=self.selection,
                                           by=result["by"], grid=result["grid"],
                                           **relocation_provenance(self.agents.checkpoint),
                                           **({"frontier_scorer": scorer} if scorer else {}))
            print(f"saved the switch settings to {saved}; `run --agent stratxplore --checkpoint ...` uses them")
        return result

    def _fit_frontier(self, context: Context, policy, base, seen):
        from .frontier_learning import fit_frontier_scorer

        train = fixed_sample(load_task(self.dataset, "train", context.source, context.graphs),
                             FRONTIER_TRAIN_EPISODES)
        base, scorer = fit_frontier_scorer(policy, policy.observations, base, train, fixed_sample(seen, 300),
                                           context.graphs, _steps(self), progress=context.progress)
        held = scorer["held_out"]
        print(f"frontier scorer: picks the frontier closest to the goal in {held['learned']['picks_closest']:.1%} "
              f"of {held['decisions']} held-out {self.selection} explorations (the paper's S "
              f"{held['score']['picks_closest']:.1%}, the nearest {held['nearest']['picks_closest']:.1%}, the "
              f"planner {held['planner']['picks_closest']:.1%})")
        return base, scorer

    def _heuristic(self, context: Context) -> dict:
        from ..agents.heuristic import HEURISTIC_SWITCH
        from ..recovery import RecoveryConfig
        from .recovery_study import CALIBRATION_GRID, calibrate_heuristic_switch

        factory = context.factory
        seen, unseen = self._episodes(context)
        result = calibrate_heuristic_switch(
            factory.make("heuristic").policy, factory.observations(), factory.recovery_config(None), seen, unseen,
            context.graphs, self.thresholds or CALIBRATION_GRID, _steps(self), progress=context.progress,
            spl_tolerance=self.spl_tolerance)
        result.update(dataset=self.dataset, chosen_on=self.selection, episodes=self.first, max_steps=_steps(self))
        default = HEURISTIC_SWITCH[self.dataset]
        same = RecoveryConfig(**default) == RecoveryConfig(**result["switch"])
        print(f"HEURISTIC_SWITCH[{self.dataset!r}] (agents/heuristic.py), which heuristic+recovery runs, "
              + ("is this choice" if same else f"differs from this choice: it holds {dict(default)}"))
        return result

    def render(self, result: dict) -> str:
        from .recovery_study import calibration_markdown, switch_calibration_markdown

        return switch_calibration_markdown(result) if result.get("policy") == "heuristic" else \
            calibration_markdown(result)


@register
@dataclass(frozen=True)
class KidnapStudy(Study):
    name = "kidnap"
    help = "relocate each agent once mid-episode (Visited, Guiding, 3-hop, Close; Table III)"
    default_out = "results/kidnap"

    split: ValSplit = option("val_unseen", "the split")
    seeds: tuple[int, ...] = option((0, 1, 2), "the kidnaps' seeds", distinct=True)
    scenarios: tuple[Literal["visited", "guiding", "3-hop", "close"], ...] = option(
        ("visited", "guiding", "3-hop", "close"), "the scenarios")
    kidnapped: tuple[Kidnapped, ...] = option(("heuristic", "heuristic+recovery", "neural", "stratxplore"),
                                              "the agents kidnapped", flag="--agents")
    episodes: int | None = option(None, "a fixed random sample of the split (default: all of it)")
    radius: float = option(3.0, "Close: metres from the reference path")
    max_steps: int = option(15, "actions before an episode is stopped")

    def __post_init__(self):
        _checked(self, at_least_1=("episodes", "max_steps"), at_least_0=("radius",))

    def run(self, context: Context) -> dict:
        from ..data.io import write_json_atomic
        from .kidnap import kidnap_study
        from .step_log import split_sample

        episodes = split_sample(context.source, context.graphs, self.split, self.episodes)
        agents = {name: context.factory.make(name) for name in self.kidnapped}

        def save(agent, scenario, seed, trajectories):
            if context.out is not None:
                name = f"{agent.replace('+', '_')}_{scenario}_seed{seed}.json"
                write_json_atomic(context.out / "trajectories" / name, trajectories)

        results = kidnap_study({name: (lambda a=agent: a) for name, agent in agents.items()}, episodes,
                               context.graphs, list(self.scenarios), list(self.seeds), self.max_steps, self.radius,
                               progress=context.progress, save=save)
        return {"split": self.split, "episodes": len(episodes), "seeds": list(self.seeds),
                "checkpoint": str(self.agents.checkpoint), "results": results}

    def render(self, result: dict) -> str:
        from .kidnap import kidnap_markdown

        return kidnap_markdown(result["results"], result["split"], result["seeds"])


@register
@dataclass(frozen=True)
class RelocationStudy(Study):
    """What stratxplore does once kidnapped (``experiments.relocation_study``), saved beside its checkpoint."""

    name = "relocation"
    help = "choose what stratxplore does once kidnapped (how far it walks back, and where) on kidnaps of the " \
           "selection split; saved beside the checkpoint"
    uses = ("planner", "switch")

    dataset: Literal["r2r"] = option("r2r", "the task")
    selection: Selection = option("heldout", SELECTION_HELP)
    return_steps: tuple[int, ...] = option((0, 1, 2, 3), "the walks back tried: at most N moves (0: none)",
                                           distinct=True, metavar="N")
    return_thresholds: tuple[float, ...] = option((0.5, 0.7, 1.0), "the gates tried: walk back only where every "
                                                  "candidate's S_conf at the landing is below C", distinct=True,
                                                  metavar="C")
    seeds: tuple[int, ...] = option((0, 1, 2), "the kidnaps' seeds", distinct=True)
    episodes: int | None = option(None, "a fixed random sample of N selection episodes (default: all; nothing is "
                                        "saved)", metavar="N")
    radius: float = option(3.0, "Close: metres from the reference path")
    max_steps: int = option(15, "actions before an episode is stopped")
    save: bool = option(True, "save the choice made on the whole selection split beside the checkpoint")

    def __post_init__(self):
        _checked(self, at_least_1=("episodes", "max_steps"), at_least_0=("radius",))
        if self.agents.checkpoint is None:
            raise ValueError("study relocation needs --checkpoint (the planner stratxplore wraps)")
        if any(n < 0 for n in self.return_steps) or not all(0 <= c <= 1 for c in self.return_thresholds):
            raise ValueError("return_steps must each be >= 0 and return_thresholds each in [0, 1]")
        swept = sorted(k for k in self.agents.switch if k in ("relocated_return_steps", "relocated_return_threshold"))
        if swept:
            raise ValueError(f"--switch {swept[0]} is what this study chooses: leave it out")

    def run(self, context: Context) -> dict:
        from ..agents.policy import PolicyAgent
        from ..agents.recovery_agent import RecoveryAgent
        from .relocation_study import choose_relocation, save_relocation

        factory = context.factory
        policy = factory.neural_policy()
        config, relocation = factory.recovery_config("neural"), factory.relocation_config("neural")
        learned = factory.learned_switch() if config.switch == "learned" else None

        def wrapped(steps: int, gate: float):
            agent = RecoveryAgent(policy, policy.observations, config, learned=learned,
                                  relocation=replace(relocation, return_steps=steps, return_threshold=gate))
            agent.name = "stratxplore"
            return agent

        episodes = fixed_sample(_selection(self, context), self.episodes)
        result = choose_relocation(lambda: PolicyAgent(policy), wrapped, episodes, context.graphs, self.return_steps,
                                   self.return_thresholds, self.seeds, self.max_steps, self.radius, context.progress)
        result.update(chosen_on=self.selection, checkpoint=str(self.agents.checkpoint))
        # Saved only when chosen on the whole split for the switch saved beside the checkpoint (no --switch).
        if self.save and self.episodes is None and not self.agents.switch:
            where = save_relocation(self.agents.checkpoint, result["chosen"], f"{self.selection} kidnaps, seeds "
                                    f"{', '.join(map(str, self.seeds))} (study relocation)", result["by"])
            print(f"saved {', '.join(f'{k}={v}' for k, v in result['chosen'].items())} to {where}")
        return result

    def render(self, result: dict) -> str:
        from .relocation_study import relocation_markdown

        return relocation_markdown(result)


@dataclass(frozen=True)
class _TaskStudy(Study):
    """Every agent on the val splits of one task, beside the paper's table."""

    dataset = "r2r"

    splits: tuple[ValSplit, ...] = option(("val_seen", "val_unseen"), "the splits to run on")
    compared: tuple[Compared, ...] | None = option(None, "the agents (default: all of them)", flag="--agents")
    episodes: int | None = option(None, SAMPLE_HELP)
    max_steps: int | None = option(None, STEP_HELP)

    def __post_init__(self):
        _checked(self, at_least_1=("episodes", "max_steps"))

    def run(self, context: Context) -> dict:
        from ..agents.factory import AGENTS, NEEDS_CHECKPOINT
        from .tables import compare_agents

        # every agent unless told, those that need a planner where there is one
        names = self.compared or [a for a in AGENTS if self.agents.checkpoint or a not in NEEDS_CHECKPOINT]
        results, sizes = {}, {}
        for split in self.splits:
            episodes = load_task(self.dataset, split, context.source, context.graphs)
            sizes[split] = len(episodes)
            results[split] = compare_agents([context.factory.make(name) for name in names],
                                            fixed_sample(episodes, self.episodes), context.graphs,
                                            max_steps=_steps(self), progress=context.progress)
        return {"dataset": self.dataset, "checkpoint": str(self.agents.checkpoint), "max_steps": _steps(self),
                "split_sizes": sizes, "results": results}

    def render(self, result: dict) -> str:
        from .paper import TABLE_I
        from .tables import task_markdown

        return task_markdown(self.dataset, result["results"], result["split_sizes"], result["max_steps"],
                             TABLE_I if self.dataset == "r2r" else None)


@register
@dataclass(frozen=True)
class R2RStudy(_TaskStudy):
    name = dataset = "r2r"
    help = "every agent on both val splits of R2R, beside the paper's Table I"
    default_out = "results/r2r"


@register
@dataclass(frozen=True)
class R4RStudy(_TaskStudy):
    name = dataset = "r4r"
    help = "every agent on both val splits of R4R, beside the paper's Table II"
    default_out = "results/r4r"

    episodes: int | None = option(1000, "a fixed random sample of each split (default: 1000; R4R val_unseen has "
                                        "45,234)")


@register
@dataclass(frozen=True)
class AblationsStudy(Study):
    name = "ablations"
    help = "upper bounds and ablations of recovery around the planner and the heuristic"
    default_out = "results/ablations"

    splits: tuple[ValSplit, ...] = option(("val_seen", "val_unseen"), "the splits to run on")
    wrapped: tuple[Literal["neural", "heuristic"], ...] = option(
        ("neural", "heuristic"), "the policies recovery wraps (neural needs --checkpoint)")
    episodes: int | None = option(None, SAMPLE_HELP)
    groups: tuple[AblationGroup, ...] | None = option(None, "only the rows of these groups (and the policy alone; "
                                                            "default: every row)", distinct=True)
    max_steps: int = option(15, "actions before an episode is stopped")

    def __post_init__(self):
        _checked(self, at_least_1=("episodes", "max_steps"))
        if "neural" in self.wrapped and self.agents.checkpoint is None:
            raise ValueError("the neural planner's ablations need --checkpoint (or --wrapped heuristic)")

    def run(self, context: Context) -> dict:
        from .ablations import run_ablations
        from .step_log import split_sample

        factory = context.factory
        episodes = {split: split_sample(context.source, context.graphs, split, self.episodes)
                    for split in self.splits}
        results, bases = {}, {}
        for name in self.wrapped:
            learned = None
            if name == "neural":
                from ..recovery.learned_switch import load_learned_frontier, load_learned_switch
                from .ablations import Learned

                policy = factory.neural_policy()
                observations, base = policy.observations, factory.recovery_config("neural")
                model = load_learned_switch(self.agents.checkpoint)
                if model is not None:
                    learned = Learned(model, factory.learned_recovery_config(),
                                      load_learned_frontier(self.agents.checkpoint))
            else:
                # Around the paper's switch, not HEURISTIC_SWITCH: that one explores only out of dead ends (13% of
                # the val_seen sample), so every row but never and always ran the same explorations (SR 21.75 to
                # 22.00) and no bound showed.
                policy = factory.make("heuristic").policy
                observations, base = factory.observations(), factory.recovery_config(None)
            bases[name] = asdict(base)
            results[name] = {split: run_ablations(policy, observations, base, eps, context.graphs, self.max_steps,
                                                  progress=context.progress, whole_map=name == "neural",
                                                  learned=learned, groups=self.groups)
                             for split, eps in episodes.items()}
        return {"checkpoint": str(self.agents.checkpoint), "episodes": self.episodes, "base": bases,
                "groups": self.groups,
                "results": results, "sizes": {split: len(eps) for split, eps in episodes.items()}}

    def render(self, result: dict) -> str:
        from .ablations import ablations_markdown

        return ablations_markdown(result["results"], result["sizes"])


@dataclass(frozen=True)
class _PlannerLook(Study):
    """A look at what a checkpoint's planner does on (a fixed sample of) one split; prints its summary."""

    uses = ("planner",)

    split: Split = option("val_unseen", "the split")
    episodes: int | None = option(None, "a fixed random sample of the split (default: all of it)")
    max_steps: int = option(15, "actions before an episode is stopped")

    def __post_init__(self):
        _checked(self, at_least_1=("episodes", "max_steps"))
        if self.agents.checkpoint is None:
            raise ValueError(f"study {self.name} needs --checkpoint")


@register
@dataclass(frozen=True)
class PlannerStudy(_PlannerLook):
    name = "planner"
    help = "teacher-forced accuracy by step and direction, the left/right swap test, when the planner stops"

    train_episodes: int = option(200, "the train sample's size")

    def __post_init__(self):
        super().__post_init__()
        _checked(self, at_least_1=("train_episodes",))

    def run(self, context: Context) -> dict:
        from .planner_study import run_planner_study

        return run_planner_study(context.factory.neural_policy(), self.split, context.source, context.graphs,
                                 episodes=self.episodes, train_episodes=self.train_episodes,
                                 max_steps=self.max_steps, progress=context.progress)

    def render(self, result: dict) -> str:
        from .planner_study import planner_summary

        return planner_summary(result, self.split)


@register
@dataclass(frozen=True)
class ConfidenceStudy(_PlannerLook):
    name = "confidence"
    help = "the recovery confidence as a detector of being on course: ROC AUC, reliability, shares below " \
           "thresholds, the F1-best threshold; the switches saved beside the checkpoint at their operating points"

    @property
    def title(self) -> str:
        return f"Recovery confidence on {self.split}"

    def run(self, context: Context) -> dict:
        from ..recovery.learned_switch import load_learned_switch
        from .confidence_study import run_confidence_study
        from .step_log import split_sample
        from .switch_study import judge_detector

        policy = context.factory.neural_policy()
        result = run_confidence_study(policy, self.split, context.source, context.graphs, episodes=self.episodes,
                                      max_steps=self.max_steps, progress=context.progress)
        learned = load_learned_switch(self.agents.checkpoint)
        in_use = context.factory.recovery_config("neural")
        paper = in_use if in_use.switch == "threshold" else None  # the paper's switch, where it is the one in use
        if learned is None and paper is None:
            return result
        # What the learned switch reads, at the threshold it was chosen with, and the paper's switch at its own.
        threshold = context.factory.learned_recovery_config().gain_threshold if learned is not None else None
        episodes = split_sample(context.source, context.graphs, self.split, self.episodes)
        judged = judge_detector(policy, policy.observations, learned, threshold, episodes, context.graphs,
                                self.max_steps, context.progress, paper)
        common = {k: judged[k] for k in ("confidence_auc", "off_course_share", "steps")}
        if learned is not None:
            result["learned_switch"] = {"gain_threshold": threshold, "learned": judged["learned"], **common}
        if paper is not None:
            result["paper_switch"] = {"confidence_threshold": paper.confidence_threshold,
                                      "switch_candidates": paper.switch_candidates, "paper": judged["paper"], **common}
        return result

    def render(self, result: dict) -> str:
        from .confidence_study import confidence_summary
        from .switch_study import detector_markdown, paper_detector_markdown

        table = confidence_summary(result, self.title)
        if "paper_switch" in result:
            table += "\n\n" + paper_detector_markdown({self.split: result["paper_switch"]})
        if "learned_switch" in result:
            table += "\n\n" + detector_markdown({self.split: result["learned_switch"]})
        return table

    def write(self, out, result: dict, table: str) -> None:
        from .confidence_study import reliability_png

        super().write(out, result, table)
        reliability_png(result, out / "reliability.png", self.title)


@register
@dataclass(frozen=True)
class SwitchStudy(Study):
    """The learned switch of a planner (``experiments.switch_study``), saved beside its checkpoint."""

    name = "switch"
    help = "fit the learned switch on forks of train episodes (explore now, or go on), choose its kind, gain " \
           "threshold and cap on the selection split, judge it as a detector; saved beside the checkpoint"
    uses = ("planner",)
    default_out = "results/learned_switch"

    dataset: Dataset = option("r2r", "the task")
    selection: Selection = option("heldout", SELECTION_HELP)
    train_episodes: int = option(4000, "fork a fixed random sample of N train instructions", metavar="N")
    perturb: float = option(0.5, "the share of train episodes given one random move before their forks, so that "
                                 "their states look like unseen houses'")
    kinds: tuple[Literal["trees", "linear"], ...] = option(("trees", "linear"), "the kinds of model compared",
                                                           distinct=True)
    thresholds: tuple[float, ...] = option((0.0, 0.03, 0.06, 0.09, 0.12, 0.15), "the gain thresholds tried")
    caps: tuple[int, ...] = option((1, 2), "the exploration caps tried (the forks explore once)")
    stop_thresholds: tuple[float, ...] = option((), "cross the grid with the stop rule (stop_threshold=P, not the "
                                                    "paper's) at each P given, and the rule off (default: off)",
                                                metavar="P")
    frontier_ranks: int = option(1, "fork to each of the best K frontiers and learn the frontier choice from what "
                                    "they led to (1: the best S only)", metavar="K")
    spl_tolerance: float | None = option(1.0, "choose only among runs whose selection SPL is at most X below the "
                                              "planner alone's (none: by SR alone)", metavar="X|none")
    episodes: int | None = option(None, "a fixed random sample of N episodes of the selection split and of "
                                        "val_unseen (default: the selection split whole, val_unseen whole on R2R "
                                        "and its fixed 1,000-episode sample on R4R; nothing is saved)", metavar="N")
    seed: int = option(0, "of the perturbations and the model")
    max_steps: int | None = option(None, STEP_HELP)

    def __post_init__(self):
        _checked(self, at_least_1=("train_episodes", "episodes", "max_steps", "frontier_ranks"),
                 at_least_0=("spl_tolerance", "seed"), fractions=("perturb",))
        if self.agents.checkpoint is None:
            raise ValueError("study switch needs --checkpoint (the planner whose switch it fits)")
        if any(c < 1 for c in self.caps):
            raise ValueError(f"caps must each be >= 1, got {min(self.caps)!r}")
        bad = [p for p in self.stop_thresholds if not 0 <= p <= 1]
        if bad:
            raise ValueError(f"stop_thresholds must each be in [0, 1], got {bad[0]!r}")

    def run(self, context: Context) -> dict:
        import numpy as np

        from ..agents.recovery_agent import load_recovery_settings, split_settings
        from ..recovery import RecoveryConfig
        from .forks import ForkConfig, Forks, collect_forks, collected_before, forks_made_with, perturbation, save_forks
        from .switch_study import against_saved, choose_frontier, choose_switch, judge_detector, keep_learned_switch

        graphs, steps = context.graphs, _steps(self)
        policy = context.factory.neural_policy()
        every = load_task(self.dataset, "train", context.source, graphs)
        train = fixed_sample(every, self.train_episodes)
        config = ForkConfig(perturb=self.perturb, seed=self.seed, max_steps=steps, ranks=self.frontier_ranks)
        made_with = forks_made_with(self.agents.checkpoint, self.dataset, self.train_episodes, config)
        if context.out is not None and collected_before(context.out, made_with):
            forks = Forks.load(context.out / "forks.npz")  # an interrupted run's, of these weights and options
            print(f"read the forks collected before in {context.out} (of the same weights and options)")
        else:
            forks = collect_forks(policy, policy.observations, train, graphs, config, progress=context.progress)
            if context.out is not None:
                save_forks(context.out, forks, made_with)
        scan = {ep.instr_id: ep.scan for ep in every}
        strangers = sorted(set(forks.instr_id.tolist()) - set(scan))
        if strangers:
            from ..data.errors import DataError

            raise DataError(str(context.out / "forks.npz"), f"episode {strangers[0]}", f"{len(strangers)} forked "
                            f"episodes are not in {self.dataset} train (forks of the held-out houses, from before "
                            "the split?)")
        scans = np.array([scan[i] for i in forks.instr_id])
        selection, unseen = _chosen_and_reported(self, context)
        chosen = choose_switch(policy, policy.observations, forks, scans, selection, graphs, self.kinds,
                               self.thresholds, self.caps, steps, self.spl_tolerance, self.seed, context.progress,
                               self.stop_thresholds)
        frontier = choose_frontier(policy, policy.observations, forks, scans, chosen, selection, graphs, steps,
                                   self.spl_tolerance, context.progress) if forks.rank.max(initial=0) > 0 else None
        model, switch = chosen.pop("model"), chosen.pop("config")
        if frontier is not None:
            learned_frontier = frontier.pop("config")
            if frontier["chosen"] == "learned":
                switch = learned_frontier
        detector = {split: judge_detector(policy, policy.observations, model, switch.gain_threshold, eps, graphs,
                                          steps, context.progress)
                    for split, eps in ((self.selection, selection), ("val_unseen", unseen))}
        explored = forks.explored & (forks.rank == 0)
        by_id = {ep.instr_id: ep for ep in train}
        perturbed = np.array([perturbation(by_id[i], config) is not None for i in forks.instr_id])
        shift = {name: {"off_course": float(forks.off_course[rows].mean()), "rows": int(rows.sum()),
                        "success": float(np.mean([forks.continue_success[rows][forks.instr_id[rows] == i][0]
                                                  for i in np.unique(forks.instr_id[rows])]))}
                 for name, rows in (("perturbed", perturbed), ("as walked", ~perturbed)) if rows.any()}
        result = {**chosen, "checkpoint": str(self.agents.checkpoint), "chosen_on": self.selection,
                  "selection_episodes": len(selection), "by": chosen["grids"][chosen["kind"]]["by"],
                  "detector": detector, "forks": {
                      "episodes": len(set(forks.instr_id.tolist())), "rows": len(forks),
                      "perturb": self.perturb,
                      "wins": int((forks.gain[explored] > 0).sum()), "loses": int((forks.gain[explored] < 0).sum()),
                      "same": int((forks.gain[explored] == 0).sum()), "shift": shift},
                  "config": {"switch": switch.switch, "gain_threshold": switch.gain_threshold,
                             "max_explorations": switch.max_explorations, "frontier_choice": switch.frontier_choice,
                             "stop_threshold": switch.stop_threshold},
                  **({"frontier": frontier} if frontier is not None else {})}
        # The paper's switch calibrated for these weights before (``study calibrate``) is the one to beat.
        own, _ = split_settings(load_recovery_settings(self.agents.checkpoint))
        if own and own.get("switch", "threshold") == "threshold" and not chosen["off"]:
            best = frontier["runs"][frontier["chosen"]] if frontier is not None else chosen["chosen"]
            result["saved_switch"] = against_saved(policy, policy.observations, RecoveryConfig(**own), best,
                                                   selection, graphs, steps, context.progress)
        if self.episodes is None and not chosen["off"]:
            in_use = result.get("saved_switch", {}).get("kept") != "saved"
            saved = keep_learned_switch(self.agents.checkpoint, model, switch, in_use, self.selection, result["by"],
                                        f"{len(forks)} forks of {result['forks']['episodes']} train episodes",
                                        frontier)
            print(f"saved the learned switch to {saved}" + (", and switch=learned beside the checkpoint" if in_use
                  else "; the paper's switch saved for the checkpoint scores higher on the selection split and "
                       "stays the one in use (--switch switch=learned runs the learned one)"))
        return result

    def render(self, result: dict) -> str:
        from .switch_study import switch_markdown

        return switch_markdown(result)


@register
@dataclass(frozen=True)
class DetectorStudy(Study):
    """The progress detector of a planner (``experiments.detector_study``), saved beside its checkpoint as the
    learned switch in use where it beats the switch in use."""

    name = "detector"
    help = "fit a progress detector (the chance of being lost) on the planner's own rollouts of train episodes, " \
           "judge it beside the confidence, and run it as the switch on the selection split and val_unseen; " \
           "saved as the switch in use where it beats it"
    uses = ("planner",)
    default_out = "results/progress_detector"

    dataset: Dataset = option("r2r", "the task")
    selection: Selection = option("heldout", SELECTION_HELP)
    train_episodes: int = option(5000, "roll out a fixed random sample of N train instructions", metavar="N")
    perturb: float = option(0.5, "the share of train episodes given one random move, so that their states look "
                                 "like unseen houses'")
    thresholds: tuple[float, ...] = option((0.5, 0.6, 0.7, 0.8, 0.9), "the chances of being lost above which the "
                                                                "switch fires, tried", distinct=True)
    caps: tuple[int, ...] | None = option(None, "the exploration caps crossed with the thresholds (default: the "
                                                "switch in use's)", distinct=True)
    stop_thresholds: tuple[float, ...] = option((), "cross the grid with the stop rule (stop_threshold=P) at each P "
                                                    "given, beside the switch in use's rule", metavar="P",
                                                distinct=True)
    spl_tolerance: float | None = option(1.0, "choose only among runs whose selection SPL is at most X below the "
                                              "planner alone's (none: by SR alone)", metavar="X|none")
    episodes: int | None = option(None, "a fixed random sample of N episodes of the selection split and of "
                                        "val_unseen (default: as study switch; nothing is saved)", metavar="N")
    save: bool = option(True, "save the detector beside the checkpoint as its learned switch in use where it beats "
                              "the switch in use on the whole selection split (--no-save: the report only)")
    seed: int = option(0, "of the perturbations and the model")
    max_steps: int | None = option(None, STEP_HELP)

    def __post_init__(self):
        _checked(self, at_least_1=("train_episodes", "episodes", "max_steps"), at_least_0=("spl_tolerance", "seed"),
                 fractions=("perturb",))
        if self.agents.checkpoint is None:
            raise ValueError("study detector needs --checkpoint (the planner whose rollouts it learns from)")
        bad = [t for t in self.thresholds if not 0 <= t <= 1]
        if bad:
            raise ValueError(f"thresholds must each be in [0, 1], got {bad[0]!r}")
        if any(c < 1 for c in self.caps or ()):
            raise ValueError(f"caps must each be >= 1, got {min(self.caps)!r}")
        bad = [p for p in self.stop_thresholds if not 0 <= p <= 1]
        if bad:
            raise ValueError(f"stop_thresholds must each be in [0, 1], got {bad[0]!r}")

    def run(self, context: Context) -> dict:
        from .detector_study import run_detector_study

        graphs = context.graphs
        policy = context.factory.neural_policy()
        train = fixed_sample(load_task(self.dataset, "train", context.source, graphs), self.train_episodes)
        selection, unseen = _chosen_and_reported(self, context)
        in_use = context.factory.recovery_config("neural")
        model = context.factory.learned_switch() if in_use.switch == "learned" else None
        result = run_detector_study(policy, policy.observations, in_use, train, selection, unseen, graphs,
                                    self.thresholds, _steps(self), self.perturb, self.spl_tolerance, self.seed,
                                    context.progress, model, self.caps, self.stop_thresholds)
        detector, saves = result.pop("model"), self.saves(result)
        if saves:
            from .detector_study import save_detector

            saved = save_detector(self.agents.checkpoint, detector, result, in_use, self.selection)
            print(f"saved the progress detector to {saved}, and switch=learned beside the checkpoint")
        return {**result, "checkpoint": str(self.agents.checkpoint), "chosen_on": self.selection, "saved": saves}

    def saves(self, result: dict) -> bool:
        """Whether the detector is saved as the switch in use: it beat the switch in use on the whole selection
        split (not a sample of ``episodes``), and the study was not told ``save=False``."""
        return self.save and self.episodes is None and result["beats_in_use"]

    def render(self, result: dict) -> str:
        from .detector_study import detector_study_markdown

        return detector_study_markdown(result, self.selection)


@register
@dataclass(frozen=True)
class OpeningPriorStudy(Study):
    """The opening prior of a planner (``experiments.opening_prior_study``), saved beside its checkpoint."""

    name = "prior"
    help = "choose the opening prior's BETA on the selection split by first-step accuracy, report val_unseen; " \
           "saved beside the checkpoint"
    uses = ("planner",)

    dataset: Literal["r2r"] = option("r2r", "the task")
    selection: Selection = option("heldout", SELECTION_HELP)
    betas: tuple[float, ...] = option((0.0, 0.5, 1.0, 1.5, 2.0, 3.0), "the BETAs tried", distinct=True)
    episodes: int | None = option(None, "a fixed random sample of N episodes of each split (default: all; nothing "
                                        "is saved)", metavar="N")
    save: bool = option(True, "save the BETA chosen on the whole selection split beside the checkpoint")

    def __post_init__(self):
        _checked(self, at_least_1=("episodes",))
        if self.agents.checkpoint is None:
            raise ValueError("study prior needs --checkpoint (the planner whose prior it chooses)")
        if any(b < 0 for b in self.betas):
            raise ValueError(f"betas must each be >= 0, got {min(self.betas)!r}")

    def run(self, context: Context) -> dict:
        from ..agents.neural import save_policy_settings
        from .opening_prior_study import choose_opening_prior

        selection = fixed_sample(_selection(self, context), self.episodes)
        unseen = fixed_sample(load_task(self.dataset, "val_unseen", context.source, context.graphs), self.episodes)
        policy = context.factory.neural_policy()
        result = choose_opening_prior(policy, selection, unseen, context.graphs, self.betas, self.selection,
                                      context.progress)
        result["checkpoint"] = str(self.agents.checkpoint)
        if self.save and self.episodes is None:
            saved = save_policy_settings(self.agents.checkpoint, result["chosen"], chosen_on=self.selection,
                                         by=result["by"])
            print(f"saved opening_prior={result['chosen']} to {saved}")
        return result

    def render(self, result: dict) -> str:
        from .opening_prior_study import opening_prior_markdown

        return opening_prior_markdown(result)


@register
@dataclass(frozen=True)
class StoppingStudy(Study):
    """Where an agent stops, by reference length (``experiments.stopping``)."""

    name = "stopping"
    help = "where the agent stops by reference length: short of the goal, past it, or astray"
    uses = ("planner", "switch")

    dataset: Dataset = option("r2r", "the task")
    split: ValSplit = option("val_unseen", "the split")
    agent: Literal["neural", "stratxplore"] = option("neural", "the agent")
    episodes: int | None = option(None, "a fixed random sample of the split (default: all; R4R val_unseen has "
                                        "45,234, its reported sample 1,000)", metavar="N")
    max_steps: int | None = option(None, STEP_HELP)

    def __post_init__(self):
        _checked(self, at_least_1=("episodes", "max_steps"))
        if self.agents.checkpoint is None:
            raise ValueError("study stopping needs --checkpoint")

    def run(self, context: Context) -> dict:
        from ..eval.runner import run_agent
        from .stopping import stop_records, stopping_table

        episodes = fixed_sample(load_task(self.dataset, self.split, context.source, context.graphs), self.episodes)
        trajectories = run_agent(context.factory.make(self.agent), episodes, context.graphs, max_steps=_steps(self),
                                 progress=context.progress)
        records = stop_records(context.graphs, episodes, trajectories)
        return {"dataset": self.dataset, "split": self.split, "agent": self.agent, "episodes": len(episodes),
                "max_steps": _steps(self), "checkpoint": str(self.agents.checkpoint),
                "table": stopping_table(records)}

    def render(self, result: dict) -> str:
        from .stopping import stopping_markdown

        return stopping_markdown(result)


def _chosen_and_reported(study, context: Context) -> tuple[list, list]:
    """The episodes a learned switch or detector is chosen on and reported on: the selection split's and
    val_unseen's, each whole (R4R's fixed samples) or a fixed sample of ``study.episodes``."""
    unseen = load_task(study.dataset, "val_unseen", context.source, context.graphs)
    return (fixed_sample(_selection(study, context), study.episodes),
            fixed_sample(unseen, study.episodes or (R4R_SELECTION if study.dataset == "r4r" else None)))


def _selection(study, context: Context) -> list:
    """The episodes a study chooses on (``study.selection``; on R4R heldout, whose 25,278 episodes would take hours
    per choice, its fixed sample of ``R4R_SELECTION``). Choosing on the held-out houses is fair only for weights that
    never trained on them: a checkpoint from before the split must choose on val_seen."""
    from ..data.errors import DataError
    from ..model.weights import read_state, trained_without_heldout

    checkpoint = study.agents.checkpoint
    if study.selection == "heldout" and checkpoint is None:
        raise DataError("--selection heldout", None, "the heuristic is calibrated on train's released houses, the "
                        "held-out ones included (AgentFactory.heuristic_config): choose its switch with --selection "
                        "val_seen")
    if study.selection == "heldout" and checkpoint is not None and not trained_without_heldout(read_state(checkpoint)):
        raise DataError(str(checkpoint), None, "trained on the held-out houses (it predates the selection split or "
                        "starts from weights that do): choose on them and you reward memorised houses; pass "
                        "--selection val_seen")
    episodes = load_task(study.dataset, study.selection, context.source, context.graphs)
    return fixed_sample(episodes, R4R_SELECTION) if study.dataset == "r4r" and study.selection == "heldout" \
        else episodes
