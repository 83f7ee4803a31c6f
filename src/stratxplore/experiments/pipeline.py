"""The pipeline that builds a checkpoint: its stages in one versioned YAML file, run by ``stratxplore pipeline``.

A stage is a training run (a config, the ``--set`` changes to it, and the earlier stage whose best weights it starts
from, or a weights file) or a study of an earlier stage's planner (its options, and ``--switch`` settings), which
saves what it chooses beside the weights (the opening prior, the recovery switch). ``publish`` names the stage
whose weights, configuration and saved settings become the checkpoint. Every stage writes its own folder under the
pipeline's; a stage that finished is not run again, one that stopped half-way resumes, so the pipeline continues
across sessions (``only`` runs some stages alone, on the finished output of those they read). The file is checked
whole before any stage runs: unknown keys, a config that does not load, an ``init`` that names no earlier training
stage, a study's options. A study stage's ``table`` is a results folder its table and figures are copied to
whenever the pipeline runs, so a rerun with every stage done writes them again.

    version: 1
    checkpoint: results/checkpoints/default.weights.pt
    stages:
      - name: imitation
        train: configs/default.yaml
        set: {epochs: 4}
      - name: duet
        train: configs/default.yaml
        init: imitation
        set: {recipe: duet, epochs: 2, lr: 0.0001}
      - name: prior
        study: prior
        planner: duet
    publish: duet
"""

import dataclasses
import json
import shutil
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..agents.factory import AgentOptions
from ..agents.recovery_agent import SWITCH_FIELDS, switch_value
from ..data.errors import DataError
from ..data.fields import check_fields
from ..data.io import SECTIONS, atomic_write, legacy_settings_path, read_settings, settings_path, write_json_atomic
from ..data.source import DataSource
from ..env.graph import GraphStore
from ..train.config import TrainConfig, config_differences, from_dict, load_config, to_dict, with_overrides
from . import studies  # noqa: F401  (every study registers itself in STUDIES as it is imported)
from .study import RESULT, STUDIES, TABLE, Study, run_study

VERSION = 1
TOP_KEYS = {"version", "checkpoint", "stages", "publish", "table", "description"}
TRAIN_KEYS = {"name", "train", "pretrain", "set", "init", "init_weights", "description"}
STUDY_KEYS = {"name", "study", "planner", "options", "switch", "table", "description"}
WEIGHTS = "best.weights.pt"
DONE = "done.json"


@dataclass(frozen=True)
class TrainStage:
    name: str
    config: TrainConfig  # the file's config with the stage's changes
    init: str | None = None  # the earlier training stage whose best weights it starts from
    init_weights: str | None = None  # ... or a weights file (another pipeline's checkpoint)
    pretrain: bool = False  # pre-training (MLM, SAP, MRC, DP, OG), not imitation: its weights are its last.pt


@dataclass(frozen=True)
class StudyStage:
    name: str
    study: Study  # its checkpoint is the ``planner`` stage's best weights
    planner: str
    table: Path | None = None  # a results folder its table and figures are copied to, each time the pipeline runs


@dataclass(frozen=True)
class Pipeline:
    path: Path
    checkpoint: Path | None  # where ``publish`` writes: NAME.weights.pt, NAME.yaml and the saved settings
    stages: tuple[TrainStage | StudyStage, ...]
    publish: str | None  # None: a comparison of its training stages (``table``), nothing published
    table: Path | None = None  # where the table of the training stages' best epochs is written


def load_pipeline(path: str | Path, out: str | Path) -> Pipeline:
    """Read and check a pipeline file whole; ``out`` is where its stages will write (the studies' checkpoints)."""
    path, out = Path(path), Path(out)
    try:
        raw = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        raise DataError(str(path), None, f"cannot read the pipeline ({err})") from None
    where = str(path)
    if not isinstance(raw, dict):
        raise DataError(where, None, "a pipeline is a mapping with version, checkpoint, stages and publish")
    _no_unknown(raw, TOP_KEYS, where, None)
    if raw.get("version") != VERSION:
        raise DataError(where, "version", f"this stratxplore reads pipeline version {VERSION}, the file says "
                        f"{raw.get('version')!r}")
    if "stages" not in raw or ("publish" in raw) != ("checkpoint" in raw) or not ("publish" in raw or "table" in raw):
        raise DataError(where, None, "a pipeline has stages, and publishes a checkpoint (publish: STAGE, checkpoint: "
                        "FILE), writes a table of its training stages (table: FOLDER), or both")
    if not isinstance(raw["stages"], list) or not raw["stages"]:
        raise DataError(where, "stages", "must be a non-empty list of stages")
    stages: list[TrainStage | StudyStage] = []
    for i, entry in enumerate(raw["stages"]):
        stages.append(_stage(entry, i, stages, path, out))
    publish, checkpoint = raw.get("publish"), raw.get("checkpoint")
    if publish is not None and publish not in _planners(stages):
        raise DataError(where, "publish", f"names no training stage: {publish!r} (those that train the planner: "
                        f"{', '.join(_planners(stages))})")
    if checkpoint is not None and not str(checkpoint).endswith(".weights.pt"):
        raise DataError(where, "checkpoint", f"must end in .weights.pt (its settings are named after it), got "
                        f"{checkpoint!r}")
    table = raw.get("table")
    return Pipeline(path, None if checkpoint is None else Path(checkpoint), tuple(stages), publish,
                    None if table is None else Path(table))


def _planners(stages: list) -> list[str]:
    """The training stages that leave a planner's best epoch (not pre-training): what is published or studied."""
    return sorted(s.name for s in stages if isinstance(s, TrainStage) and not s.pretrain)


def _no_unknown(raw: dict, known: set[str], where: str, record: str | None) -> None:
    unknown = sorted(set(raw) - known)
    if unknown:
        raise DataError(where, record, f"unknown key {unknown[0]!r} (known: {', '.join(sorted(known))})")


def _stage(entry, i: int, before: list, path: Path, out: Path) -> TrainStage | StudyStage:
    where = str(path)
    name = entry.get("name") if isinstance(entry, dict) else None
    record = f"stage {name!r}" if isinstance(name, str) else f"stage {i + 1}"
    if not isinstance(entry, dict) or not isinstance(name, str) or not name.isidentifier():
        raise DataError(where, record, "each stage is a mapping with a name (letters, digits and _)")
    if any(s.name == name for s in before):
        raise DataError(where, record, "two stages have this name")
    if ("train" in entry) == ("study" in entry):
        raise DataError(where, record, "a stage either trains (train: CONFIG) or runs a study (study: NAME)")
    if "train" in entry:
        return _train_stage(entry, sorted(s.name for s in before if isinstance(s, TrainStage)), where, record)
    return _study_stage(entry, _planners(before), where, record, out)


def _train_stage(entry: dict, trained: list[str], where: str, record: str) -> TrainStage:
    _no_unknown(entry, TRAIN_KEYS, where, record)
    init, weights = entry.get("init"), entry.get("init_weights")
    if init is not None and init not in trained:
        raise DataError(where, record, f"init names no earlier training stage: {init!r}"
                        + (f" (earlier: {', '.join(trained)})" if trained else ""))
    if init is not None and weights is not None:
        raise DataError(where, record, "init (a stage) and init_weights (a file) are two starts: give one")
    changes = entry.get("set") or {}
    if not isinstance(entry["train"], str) or not isinstance(changes, dict):
        raise DataError(where, record, "train is a config file, set a mapping of its fields (model.hidden: 128)")
    try:  # paths are read from the current folder, as on the command line
        config = with_overrides(load_config(entry["train"]), [f"{k}={json.dumps(v)}" for k, v in changes.items()])
    except DataError as err:
        raise DataError(where, record, str(err)) from None
    if not isinstance(entry.get("pretrain", False), bool):
        raise DataError(where, record, "pretrain is true or false")
    return TrainStage(entry["name"], config, init, weights, entry.get("pretrain", False))


def _study_stage(entry: dict, trained: list[str], where: str, record: str, out: Path) -> StudyStage:
    _no_unknown(entry, STUDY_KEYS, where, record)
    if entry["study"] not in STUDIES:
        raise DataError(where, record, f"unknown study {entry['study']!r} (known: {', '.join(sorted(STUDIES))})")
    if entry.get("planner") not in trained:
        raise DataError(where, record, f"planner names no earlier training stage: {entry.get('planner')!r}")
    options = entry.get("options") or {}
    if not isinstance(options, dict):
        raise DataError(where, record, "options must be a mapping of the study's options")
    cls = STUDIES[entry["study"]]
    _no_unknown(options, {f.name for f in dataclasses.fields(cls)} - {"agents"}, where, f"{record} options")
    switch = entry.get("switch") or {}
    if not isinstance(switch, dict) or set(switch) - set(SWITCH_FIELDS):
        raise DataError(where, f"{record} switch", f"a mapping of switch settings ({', '.join(SWITCH_FIELDS)})")
    try:
        switch = {k: switch_value(k, v) for k, v in switch.items()}
    except ValueError as err:
        raise DataError(where, f"{record} switch", str(err)) from None
    try:
        study = cls(agents=AgentOptions(checkpoint=str(out / entry["planner"] / WEIGHTS), switch=switch),
                    **{k: tuple(v) if isinstance(v, list) else v for k, v in options.items()})
        check_fields(study)
    except (TypeError, ValueError) as err:
        raise DataError(where, f"{record} options", str(err)) from None
    table = entry.get("table")
    if table is not None and not isinstance(table, str):
        raise DataError(where, record, "table is the folder its table is copied to (results/NAME)")
    return StudyStage(entry["name"], study, entry["planner"], None if table is None else Path(table))


def run_pipeline(pipeline: Pipeline, out: str | Path, source: DataSource, *, progress: bool = True,
                 until: str | None = None, only: Collection[str] = (), publish: bool = True,
                 say: Callable[[str], None] = print) -> dict:
    """Run every stage not yet done (up to ``until``; or just the stages named in ``only``, whose inputs must have
    finished), then write the table and publish the checkpoint where every stage they read has finished; what
    each stage took."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    graphs = GraphStore(source)
    record = {}
    for stage in pipeline.stages:
        folder = out / stage.name
        if only and stage.name not in only:
            done = _done(stage, folder)
            if done is not None:
                record[stage.name] = done
            continue
        if isinstance(stage, StudyStage) and not (out / stage.planner / WEIGHTS).is_file():
            raise DataError(str(out / stage.planner / WEIGHTS), f"stage {stage.name!r}",
                            f"the planner it studies is missing (stage {stage.planner!r} has not run)")
        done = _done(stage, folder)
        if done is not None:
            say(f"stage {stage.name}: done ({done['seconds']} s), kept")
        else:
            say(f"stage {stage.name}: " + ("resuming" if (folder / "last.pt").exists() else "running"))
            start = time.time()
            if isinstance(stage, TrainStage):
                seconds = _train(stage, folder, out, source, progress)
            else:
                run_study(stage.study, source, graphs, folder, progress)
                seconds = time.time() - start
            done = {"stage": stage.name, "seconds": round(seconds), "ran": _what(stage)}
            write_json_atomic(folder / DONE, done, indent=2)
        record[stage.name] = done
        if isinstance(stage, StudyStage) and stage.table is not None:
            for name in (TABLE, RESULT):  # the results folder holds what the stage wrote, whole
                atomic_write(stage.table / name, lambda f, src=folder / name: _copy(src, f), binary=True)
            say(f"wrote {stage.table / TABLE}")
        if stage.name == until:
            return record
    _finish(pipeline, out, record, publish, say)
    return record


def _finish(pipeline: Pipeline, out: Path, record: dict, publish: bool, say: Callable[[str], None]) -> None:
    """The table of the training stages and the published checkpoint, each once every stage it reads is done."""
    trained = [s.name for s in pipeline.stages if isinstance(s, TrainStage) and not s.pretrain]
    if pipeline.table is not None:
        if missing := [name for name in trained if name not in record]:
            say(f"table {pipeline.table} not written: stage(s) {', '.join(missing)} have not run")
        else:
            result = stage_table(pipeline, out, record)
            write_json_atomic(pipeline.table / "result.json", result, indent=2)
            atomic_write(pipeline.table / "table.md", lambda f: f.write(stage_markdown(result) + "\n"))
            say(f"wrote {pipeline.table / 'table.md'}")
    if publish and pipeline.publish is not None:
        # Its weights with every study of them, or a checkpoint would be published without the settings they chose.
        feeds = [pipeline.publish] + [s.name for s in pipeline.stages
                                      if isinstance(s, StudyStage) and s.planner == pipeline.publish]
        if missing := [name for name in feeds if name not in record]:
            say(f"{pipeline.checkpoint} not published: stage(s) {', '.join(missing)} have not run")
        else:
            published = publish_checkpoint(out / pipeline.publish, pipeline.checkpoint)
            say(f"published {pipeline.publish} to {', '.join(map(str, published))}")


def stage_table(pipeline: Pipeline, out: Path, record: dict) -> dict:
    """Each training stage's best epoch (the one kept, chosen on its selection split): its figures on every split
    it validated, the minutes it took, and which stage the selection split prefers (SR + SPL)."""
    from ..model.weights import read_state
    from ..train.config import selection_split

    rows = []
    for stage in pipeline.stages:
        if not isinstance(stage, TrainStage) or stage.pretrain:  # pre-training validates nothing
            continue
        metrics = read_state(out / stage.name / WEIGHTS).get("metrics", {})
        splits = [s for s in stage.config.validation.splits if f"{s}_sr" in metrics]
        figures = {f"{s}_{k}": round(metrics[f"{s}_{k}"], 2) for s in splits for k in ("sr", "spl", "ndtw")}
        rows.append({"stage": stage.name, "start": stage.init or stage.init_weights,
                     "selection": selection_split(stage.config),
                     "minutes": round(record[stage.name]["seconds"] / 60, 1), **figures})
    chosen = {}
    for split in {r["selection"] for r in rows}:
        scored = [r for r in rows if r["selection"] == split and f"{split}_sr" in r]
        if scored:
            chosen[split] = max(scored, key=lambda r: r[f"{split}_sr"] + r[f"{split}_spl"])["stage"]
    return {"pipeline": str(pipeline.path), "rows": rows, "chosen": chosen}


def stage_markdown(result: dict) -> str:
    splits = [s for s in ("heldout", "val_seen", "val_unseen", "train") if any(f"{s}_sr" in r for r in result["rows"])]
    lines = [f"The training stages of `{result['pipeline']}`, each at its kept epoch (chosen on its selection split "
             "by SR + SPL; figures on the split's validation episodes as the run scored them)."
             + "".join(f" Chosen on {split}: **{stage}**." for split, stage in sorted(result["chosen"].items())), "",
             "| stage | from | " + " | ".join(f"{s} SR | {s} SPL" for s in splits) + " | minutes |",
             "|---|---|" + "---:|---:|" * len(splits) + "---:|"]
    for r in result["rows"]:
        cells = " | ".join(f"{r.get(f'{s}_sr', '')} | {r.get(f'{s}_spl', '')}" for s in splits)
        lines.append(f"| {r['stage']} | {r['start'] or 'scratch'} | {cells} | {r['minutes']} |")
    return "\n".join(lines)


def _what(stage) -> dict:
    """What a stage runs, as plain data: a finished stage must have run it."""
    if isinstance(stage, TrainStage):
        return {"config": to_dict(stage.config), "init": stage.init or stage.init_weights, "pretrain": stage.pretrain}
    options = {f.name: getattr(stage.study, f.name) for f in dataclasses.fields(stage.study) if f.name != "agents"}
    return json.loads(json.dumps({"study": stage.study.name, "planner": stage.planner, "options": options,
                                  "switch": dict(stage.study.agents.switch)}))


def _done(stage, folder: Path) -> dict | None:
    """A finished stage's record; it must have run what the file says now."""
    if not (folder / DONE).is_file():
        return None
    done = json.loads((folder / DONE).read_text())
    if isinstance(stage, TrainStage):
        ran = from_dict(done["ran"]["config"], str(folder / DONE), saved=True)
        differences = config_differences(ran, stage.config) + (
            [f"it started from {done['ran']['init']!r}"] if done["ran"]["init"] != (stage.init or stage.init_weights)
            else []) + (
            ["pretrain differs"] if done["ran"].get("pretrain", False) != stage.pretrain else [])
    else:
        differences = [] if done["ran"] == _what(stage) else ["the study's options differ"]
    if differences:
        raise DataError(str(folder), f"stage {stage.name!r}", f"finished with other settings than the file's "
                        f"({differences[0]}); remove the folder to run it again")
    return done


def _train(stage: TrainStage, folder: Path, out: Path, source: DataSource, progress: bool) -> float:
    from ..train.pretrain import Pretrainer
    from ..train.trainer import Trainer

    init = stage_weights(out / stage.init) if stage.init else stage.init_weights
    if init is not None and not Path(init).is_file():
        raise DataError(str(init), f"stage {stage.name!r}", "the weights it starts from are missing")
    resume = (folder / "last.pt").exists()
    trainer = (Pretrainer if stage.pretrain else Trainer)(stage.config, folder, source, resume=resume,
                                                          force=not resume, progress=progress, init=init)
    trainer.train()
    return trainer.state.get("seconds", 0.0)  # across every session it ran in


def stage_weights(folder: Path) -> Path:
    """The weights a training stage leaves: its best epoch's, or a pre-training's last step's."""
    return folder / WEIGHTS if (folder / WEIGHTS).exists() else folder / "last.pt"


def publish_checkpoint(stage: Path, checkpoint: Path) -> list[Path]:
    """A stage's best weights as ``checkpoint``, its configuration beside it as NAME.yaml and the settings its
    studies chose as NAME.settings.json; settings the stage has none of are removed, so no old choice is read with
    new weights. Each file is written whole (a temporary file, then renamed)."""
    name = checkpoint.name.removesuffix(".weights.pt")
    checkpoint.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for src, dst in ((stage / WEIGHTS, checkpoint), (stage / "config.yaml", checkpoint.parent / f"{name}.yaml")):
        atomic_write(dst, lambda f, src=src: _copy(src, f), binary=True)
        written.append(dst)
    settings = read_settings(stage / WEIGHTS)
    for old in (*(legacy_settings_path(checkpoint, kind) for kind in SECTIONS), settings_path(checkpoint)):
        old.unlink(missing_ok=True)  # the per-section files of before the one file too
    if settings:
        written.append(write_json_atomic(settings_path(checkpoint), settings, indent=2))
    return written


def _copy(src: Path, f) -> None:
    with open(src, "rb") as source:
        shutil.copyfileobj(source, f)


def describe(pipeline: Pipeline) -> str:
    """One line per stage: what it runs and what it starts from."""
    ends = ([f"{pipeline.checkpoint} (from stage {pipeline.publish})"] if pipeline.publish else []) + (
        [f"a table in {pipeline.table}"] if pipeline.table else [])
    lines = [f"{pipeline.path} -> {' and '.join(ends)}"]
    for s in pipeline.stages:
        if isinstance(s, TrainStage):
            c = s.config
            start = s.init or s.init_weights
            what = (f"pretrain {', '.join(t for t, w in c.pretrain.tasks.items() if w)}, {c.pretrain.steps} steps"
                    if s.pretrain else f"train {c.dataset} {c.rollout.recipe} ({c.rollout.teacher} teacher), "
                    f"{c.optim.epochs} epoch(s)")
            lines.append(f"  {s.name}: {what}, lr {c.optim.lr}" + (f", from {start}" if start else ", from scratch"))
        else:
            lines.append(f"  {s.name}: study {s.study.name} of {s.planner}'s planner")
    return "\n".join(lines)


__all__ = ["Pipeline", "StudyStage", "TrainStage", "describe", "load_pipeline", "publish_checkpoint", "run_pipeline"]
