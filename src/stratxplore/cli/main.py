"""The ``stratxplore`` command: argument parsing only, the work is done by the layers below."""

import argparse
import json
import os
import signal
import sys
import threading
from contextlib import ExitStack
from pathlib import Path

from ..agents.factory import AGENTS as COMPARED
from ..agents.factory import NEEDS_CHECKPOINT, AgentFactory
from ..data.check import check_data
from ..data.errors import DataError
from ..data.io import exclusive, settings_file
from ..data.r2r import R2R_SPLITS
from ..data.source import DATA_ROOT_ENV, DataSource
from ..env.graph import GraphStore
from ..env.tasks import DATASETS, STEP_LIMIT, load_task
from ..eval.metrics import SPL_REFERENCES
from ..features.embeddings import EMBEDDINGS
from .agents import add_agent_args, agent_options
from .options import (
    Parser,
    count,
    existing_folder,
    finite_float,
    output_file,
    output_folder,
    positive_int,
    readable_file,
)
from .studies import add_studies
from .studies import build as build_study

AGENTS = ("random", "shortest", "heuristic", "neural", "stratxplore")
STEP_HELP = "actions before an episode is stopped (default: the task's, 15 on R2R and 30 on R4R)"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parse(parser, argv)
    if not hasattr(args, "func"):
        parser.print_help()
        return 2
    previous = sys.unraisablehook
    sys.unraisablehook = lambda unraisable: _interrupt_again(unraisable, previous)
    try:
        with ExitStack() as held:
            for path in _outputs(args):
                held.enter_context(exclusive(path))
            return args.func(args) or 0
    except (DataError, ValueError) as err:
        print(f"stratxplore: error: {err}", file=sys.stderr)
        return 1
    except OSError as err:  # a file the command reads or writes: one line naming it, not a traceback
        where = f"{err.filename}: " if err.filename else ""
        print(f"stratxplore: error: {where}{err.strerror or err}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("stratxplore: interrupted; what was finished is kept, and the same command resumes resumable work "
              "(features build, train/pretrain with --resume)", file=sys.stderr)
        return 130
    finally:
        sys.unraisablehook = previous


def parse(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> argparse.Namespace:
    """The parsed command line, with the defaults that depend on other options filled in."""
    args = parser.parse_args(argv)
    if hasattr(args, "study"):  # built and checked now, before any work
        args.built = build_study(args)
    elif getattr(args, "max_steps", 0) is None:  # the task's step limit where none was given
        args.max_steps = STEP_LIMIT[args.dataset]
    return args


def _outputs(args) -> list[Path]:
    """The outputs this command writes, each held by one writer at a time (``data.io.exclusive``); in a
    distributed run, by rank 0, which writes them."""
    if os.environ.get("RANK", "0") != "0":
        return []
    return [getattr(args, name) for name in getattr(args, "outputs", ()) if getattr(args, name, None) is not None]


def _interrupt_again(unraisable, previous) -> None:
    """A Ctrl-C that lands in a finaliser (a weakref callback, a ``__del__``) is swallowed there and the work goes
    on; deliver it again so that it reaches the command, which stops with one line."""
    if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
        # From another thread, a moment later: raised here, it would be swallowed again.
        threading.Timer(0.01, os.kill, (os.getpid(), signal.SIGINT)).start()
    else:
        previous(unraisable)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="stratxplore", description="StratXplore: error-recovering VLN on R2R/R4R.")
    parser.add_argument("--version", action="version", version=_version())
    common = Parser(add_help=False)
    common.add_argument("--data-root", help=f"folder with the layout of the reference data (default: ${DATA_ROOT_ENV}, "
                                            "else the copy bundled in the package)")
    common.add_argument("--quiet", action="store_true", help="no progress bars")
    sub = parser.add_subparsers(metavar="COMMAND", parser_class=Parser)

    data = sub.add_parser("data", help="check the data, generate R4R")
    data_sub = data.add_subparsers(metavar="ACTION")
    p = data_sub.add_parser("check", parents=[common], help="verify checksums and schemas of every data file")
    p.set_defaults(func=_data_check)
    p = data_sub.add_parser("r4r", parents=[common], help="generate R4R from an R2R split")
    p.add_argument("--split", required=True, choices=[s for s in R2R_SPLITS if s != "test"])
    p.add_argument("--out", type=output_file, help="write the R4R records (JSON) here")
    p.add_argument("--stats", action="store_true", help='print one JSON line {"paths": N, "instructions": M, ...}')
    p.set_defaults(func=_data_r4r, outputs=("out",))
    p = data_sub.add_parser("augment", parents=[common], help="speaker-free augmentation: paths sampled in the "
                                                             "training houses, instructions from turns and objects")
    p.add_argument("--paths", type=positive_int, required=True, help="how many paths (3 instructions each)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=output_file, required=True, help="the paths in R2R's format (TrainConfig.augment)")
    p.set_defaults(func=_data_augment, outputs=("out",))
    p = data_sub.add_parser("encode", parents=[common], help="WordPiece-encode a split (DUET's R2R_<split>_enc.json)")
    p.add_argument("--split", required=True, choices=R2R_SPLITS)
    p.add_argument("--out", type=output_file, help="default: R2R_<split>_enc.json in the current folder")
    p.add_argument("--max-length", type=positive_int, help="truncate encodings to this many ids (ending in [SEP])")
    p.set_defaults(func=_data_encode, outputs=("out",))
    data.set_defaults(func=lambda a: data.print_help() or 2)

    features = sub.add_parser("features", help="observations built from the object annotations")
    feat_sub = features.add_subparsers(metavar="ACTION")
    p = feat_sub.add_parser("build", parents=[common], help="view features of every viewpoint into an HDF5 store")
    p.add_argument("--embedding", choices=EMBEDDINGS, default="minilm")
    p.add_argument("--out", type=output_file, help="default: $STRATXPLORE_CACHE/features/views_<embedding>.h5")
    p.set_defaults(func=_features_build)
    p = feat_sub.add_parser("objects", parents=[common], help="place objects in 3-D; report residuals as JSON")
    p.add_argument("--scans", nargs="*", help="default: all")
    p.set_defaults(func=_features_objects)
    p = feat_sub.add_parser("bev", parents=[common], help="draw the ego-centric map input at a pose (PNG)")
    p.add_argument("--scan", required=True)
    p.add_argument("--viewpoint", required=True)
    p.add_argument("--heading", type=finite_float, default=0.0, help="radians, clockwise from +y")
    p.add_argument("--embedding", choices=EMBEDDINGS, default="minilm")
    p.add_argument("--png", type=output_file, required=True)
    p.set_defaults(func=_features_bev, outputs=("png",))
    features.set_defaults(func=lambda a: features.print_help() or 2)

    p = sub.add_parser("run", parents=[common], help="run an agent on a split and write leaderboard trajectories")
    p.add_argument("--agent", required=True, choices=AGENTS)
    _task_args(p)
    p.add_argument("--out", type=output_file, required=True, help="predictions file (leaderboard JSON)")
    p.add_argument("--max-steps", type=positive_int, help=STEP_HELP)
    p.add_argument("--episodes", type=positive_int, help="a fixed random sample of the split (default: all of it)")
    p.add_argument("--recovery", action="store_true", help="wrap the heuristic's policy with the recovery module")
    add_agent_args(p)
    p.set_defaults(func=_run, outputs=("out",))

    for name, helptext in (("train", "imitation learning on R2R train (resumable, TensorBoard logs in OUT/tb)"),
                           ("pretrain", "pre-training on expert paths: MLM, SAP, MRC, DP (resumable)")):
        p = sub.add_parser(name, parents=[common], help=helptext)
        p.add_argument("--config", type=readable_file, default="configs/default.yaml", help="a preset from configs/")
        p.add_argument("--out", type=output_folder, required=True, help="run folder: checkpoints, config.yaml, tb/")
        p.add_argument("--resume", action="store_true", help="continue the run in OUT from OUT/last.pt exactly")
        p.add_argument("--force", action="store_true", help="start over in a folder that already holds a run "
                                                            "(its checkpoints are removed)")
        p.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                       help="override config fields, e.g. optim.epochs=2 model.hidden=128")
        p.add_argument("--init", type=readable_file, help="start from this checkpoint's weights (e.g. pre-training's)")
        p.add_argument("--released-variant", action="store_true",
                       help="the authors' released code's training targets: the softmax confidence target and the "
                            "swapped deviation labels (docs/recovery.md)")
        p.set_defaults(func=_train if name == "train" else _pretrain, outputs=("out",))

    p = sub.add_parser("pipeline", parents=[common], help="build a checkpoint from a pipeline file's stages "
                                                          "(training runs and the studies that choose its settings; "
                                                          "resumable stage by stage)")
    p.add_argument("file", type=readable_file, help="a pipeline file, e.g. pipelines/default.yaml")
    p.add_argument("--out", type=output_folder, help="where the stages write (default: runs/pipeline/<file name>)")
    p.add_argument("--until", metavar="STAGE", help="stop after this stage (nothing is published)")
    p.add_argument("--only", metavar="STAGE", nargs="+", default=(),
                   help="run just these stages, on the finished output of the stages they read; the table and the "
                        "checkpoint are written if every stage they come from has finished")
    p.add_argument("--no-publish", dest="publish", action="store_false",
                   help="run the stages, leave the checkpoint the file names as it is")
    p.add_argument("--check", action="store_true", help="check the file and print its stages; run nothing")
    p.set_defaults(func=_pipeline, outputs=("out",))

    p = sub.add_parser("average", parents=[common], help="the mean of several weights files of one planner (weight "
                                                         "averaging over a run's epochs, or a soup of fine-tunes)")
    p.add_argument("weights", type=readable_file, nargs="+", help="weights or checkpoint files with one configuration")
    p.add_argument("--out", type=output_file, required=True, help="the averaged weights file")
    p.set_defaults(func=_average, outputs=("out",))

    p = sub.add_parser("evaluate", parents=[common], help="score leaderboard trajectories")
    _task_args(p)
    p.add_argument("predictions", type=readable_file, help="leaderboard JSON: [{instr_id, trajectory}, ...]")
    p.add_argument("--json", action="store_true", help="print one JSON line instead of a table")
    p.add_argument("--require-all", action="store_true", help="fail if an episode of the split has no prediction")
    p.add_argument("--allow-jumps", action="store_true", help="accept moves between non-adjacent viewpoints")
    p.add_argument("--spl-reference", choices=SPL_REFERENCES, default="shortest",
                   help="SPL's reference length: the start-goal geodesic (the standard definition) or the reference "
                        "path's length (as DUET's evaluator computes it)")
    p.set_defaults(func=_evaluate)

    study = sub.add_parser("study", help="studies that write a table (OUT/table.md and OUT/result.json)")
    add_studies(study.add_subparsers(metavar="STUDY", parser_class=Parser), common)
    study.set_defaults(func=lambda a: study.print_help() or 2)

    p = sub.add_parser("compare", parents=[common], help="run the baseline agents on a split and print a metrics table")
    _task_args(p, default_split="val_unseen")
    p.add_argument("--agents", nargs="+", choices=COMPARED,
                   help="default: all of them (neural and stratxplore when --checkpoint is given)")
    p.add_argument("--max-steps", type=positive_int, help=STEP_HELP)
    p.add_argument("--episodes", type=positive_int, help="a fixed random sample of the split (default: all of it)")
    p.add_argument("--json", type=output_file, help="also write the table as JSON here")
    add_agent_args(p)
    p.set_defaults(func=_compare, outputs=("json",))

    p = sub.add_parser("show", parents=[common], help="draw one episode of a predictions file on the scan's "
                                                      "top-down graph (PNG)")
    _task_args(p)
    p.add_argument("--instr-id", required=True)
    p.add_argument("--pred", type=readable_file, required=True,
                   help="leaderboard JSON (with recovery/kidnap fields if any)")
    p.add_argument("--png", type=output_file, help="default: <instr-id>.png")
    p.set_defaults(func=_show, outputs=("png",))

    p = sub.add_parser("report", parents=[common], help="a static HTML page of the result tables and pictures of "
                                                        "sample episodes per category")
    p.add_argument("--split", default="val_unseen", choices=["val_seen", "val_unseen"])
    p.add_argument("--results", type=existing_folder, default="results",
                   help="where the studies' folders (*/table.md) and runs are")
    p.add_argument("--neural", type=readable_file,
                   help="the planner's predictions (default: RESULTS/default/neural_SPLIT.json)")
    p.add_argument("--stratxplore", type=readable_file,
                   help="the wrapped planner's (default: RESULTS/default/stratxplore_SPLIT.json)")
    p.add_argument("--kidnap", type=readable_file,
                   help="kidnapped trajectories (default: RESULTS/kidnap/trajectories/stratxplore_close_"
                        "seed0.json, when it exists)")
    p.add_argument("--per-category", type=count, default=3)
    p.add_argument("--out", type=output_folder, default="results/report")
    p.set_defaults(func=_report, outputs=("out",))

    p = sub.add_parser("mattersim-path", help="print the folder of a drop-in MatterSim module, for PYTHONPATH "
                                              "(code written for the Matterport3D simulator runs unchanged)")
    p.set_defaults(func=_mattersim_path)
    return parser


def _show(args) -> int:
    from ..eval.evaluate import load_predictions
    from ..experiments.show import draw_episode

    source, graphs = _context(args)
    episodes = {ep.instr_id: ep for ep in load_task(args.dataset, args.split, source, graphs)}
    if args.instr_id not in episodes:
        raise ValueError(f"{args.instr_id!r} is not an episode of {args.dataset} {args.split}")
    record = next((r for r in load_predictions(args.pred) if isinstance(r, dict) and
                   str(r.get("instr_id")) == args.instr_id), None)
    if record is None:
        raise DataError(str(args.pred), args.instr_id, "no trajectory for this instr_id")
    out = args.png or Path(f"{args.instr_id}.png")
    metrics = draw_episode(episodes[args.instr_id], record, graphs, out, where=str(args.pred))
    print(f"wrote {out}: SR {metrics['sr']:.0f}, SPL {metrics['spl']:.2f}, NE {metrics['ne']:.2f} m")
    return 0


def _report(args) -> int:
    from ..experiments.report import categorise, load_checked, write_report

    source, graphs = _context(args)
    episodes = load_task("r2r", args.split, source, graphs)
    neural = args.neural or args.results / "default" / f"neural_{args.split}.json"
    wrapped = args.stratxplore or args.results / "default" / f"stratxplore_{args.split}.json"
    kidnap = args.kidnap or args.results / "kidnap" / "trajectories" / "stratxplore_close_seed0.json"
    kidnapped = load_checked(kidnap, episodes, graphs) if args.kidnap or kidnap.is_file() else []
    categories = categorise(episodes, graphs, load_checked(neural, episodes, graphs),
                            load_checked(wrapped, episodes, graphs), kidnapped)
    # INDEX.md first, then each study's table under its folder's name
    tables = {p.name: p.read_text() for p in (args.results / "INDEX.md",) if p.is_file()}
    tables.update({p.parent.name: p.read_text() for p in sorted(args.results.glob("*/table.md"))})
    page = write_report(args.out, tables, episodes, graphs, categories, args.per_category)
    print(f"wrote {page} ({sum(min(args.per_category, len(v)) for v in categories.values())} pictures)")
    return 0


def _mattersim_path(args) -> int:
    from ..mattersim import shim_path

    print(shim_path())
    return 0


def _task_args(p, default_split=None):
    p.add_argument("--dataset", choices=DATASETS, default="r2r")
    p.add_argument("--split", choices=R2R_SPLITS, default=default_split, required=default_split is None)


def _context(args):
    source = DataSource.resolve(args.data_root)
    return source, GraphStore(source)


def _data_check(args) -> int:
    source = DataSource.resolve(args.data_root)
    problems = check_data(source, not args.quiet)
    for line in problems:
        print(line)
    print(f"{source}: " + ("all files match their checksums and schemas" if not problems
                           else f"{len(problems)} problem(s)"))
    return 1 if problems else 0


def _data_r4r(args) -> int:
    from ..data.io import write_json_atomic
    from ..data.r2r import load_r2r
    from ..data.r4r import generate_r4r, r4r_stats

    source, graphs = _context(args)
    records = generate_r4r(load_r2r(source, args.split), graphs)
    if args.out:
        write_json_atomic(args.out, records)
    if args.stats or not args.out:
        print(json.dumps(r4r_stats(records)))
    return 0


def _data_augment(args) -> int:
    from ..data.io import write_json_atomic
    from ..data.objects import load_objects
    from ..data.r2r import load_r2r
    from ..train.speaker_free import sample_paths

    source, graphs = _context(args)
    scans = sorted({p.scan for p in load_r2r(source, "train")})
    records = sample_paths(graphs, scans, load_objects(source), args.paths, seed=args.seed)
    write_json_atomic(args.out, records)
    print(f"wrote {len(records)} paths, {3 * len(records)} instructions, on {len(scans)} train houses to {args.out}")
    return 0


def _data_encode(args) -> int:
    from ..data.io import write_json_atomic
    from ..data.r2r import load_r2r, r2r_file
    from ..data.tokenizer import WordPieceTokenizer, encode_split

    source = DataSource.resolve(args.data_root)
    kept = {p.path_id for p in load_r2r(source, args.split)}  # validated before any is written
    # train and heldout share the released file: each keeps its own houses' records
    records = [r for r in source.read_json(r2r_file(args.split)) if r["path_id"] in kept]
    out = args.out or Path(f"R2R_{args.split}_enc.json")
    write_json_atomic(out, encode_split(records, WordPieceTokenizer(), args.max_length))
    print(f"wrote {sum(len(r['instructions']) for r in records)} encoded instructions to {out}")
    return 0


def _features_build(args) -> int:
    from ..features.build import build_view_features, default_store_path
    from ..features.embeddings import make_embedder

    source = DataSource.resolve(args.data_root)
    out = args.out or default_store_path(args.embedding)
    with exclusive(out):  # before the embeddings load: a second build stops at once
        stats = build_view_features(source, make_embedder(args.embedding), out, progress=not args.quiet)
    print(json.dumps(stats))
    return 0


def _features_objects(args) -> int:
    from ..features.objects3d import placement_report
    from ..features.scene import SceneObjects

    source, graphs = _context(args)
    scenes = SceneObjects(source, graphs)
    print(json.dumps(placement_report([scenes[s] for s in (args.scans or list(graphs))])))
    return 0


def _features_bev(args) -> int:
    from ..features.embeddings import make_embedder
    from ..features.plot import draw_bev
    from ..features.scene import SceneObjects

    source, graphs = _context(args)
    graph = graphs[args.scan]
    builder = SceneObjects(source, graphs).bev_builder(args.scan, make_embedder(args.embedding))
    draw_bev(builder, graph.node(args.viewpoint), args.heading, args.png)
    print(f"wrote {args.png}")
    return 0


def _factory(args, source, graphs) -> AgentFactory:
    return AgentFactory(source, graphs, agent_options(args, args.dataset, args.max_steps,
                                                      recovery=getattr(args, "recovery", False)))


def _train_config(args):
    from ..train.config import load_config, with_overrides

    released = ["loss.confidence_target=softmax", "loss.deviation_labels=swapped"] if args.released_variant else []
    return with_overrides(load_config(args.config), released + args.set)


def _train(args) -> int:
    from ..train.trainer import Trainer

    config = _train_config(args)
    source = DataSource.resolve(args.data_root)
    trainer = Trainer(config, args.out, source, resume=args.resume, force=args.force, progress=not args.quiet,
                      init=args.init)
    state = trainer.train()
    if trainer.rank == 0:
        print(json.dumps({"epochs": state["epoch"], "steps": state["step"], "history": state["history"]}))
    return 0


def _pipeline(args) -> int:
    from ..experiments.pipeline import describe, load_pipeline, run_pipeline

    out = args.out or Path("runs/pipeline") / args.file.stem
    pipeline = load_pipeline(args.file, out)
    names = {s.name for s in pipeline.stages}
    if args.until is not None and args.until not in names:
        raise DataError(str(args.file), None, f"--until names no stage: {args.until!r}")
    if unknown := [name for name in args.only if name not in names]:
        raise DataError(str(args.file), None, f"--only names no stage: {unknown[0]!r}")
    if args.only and args.until is not None:
        raise DataError(str(args.file), None, "--only and --until are two ways to choose the stages: give one")
    print(describe(pipeline))
    if args.check:
        return 0
    record = run_pipeline(pipeline, out, DataSource.resolve(args.data_root), progress=not args.quiet,
                          until=args.until, only=args.only, publish=args.publish and args.until is None)
    # what each stage ran is in its done.json; here, how long the stages took
    print(f"{len(record)} stage(s) done in {sum(r['seconds'] for r in record.values()) / 3600:.2f} h of runs: "
          + ", ".join(f"{name} {r['seconds']} s" for name, r in record.items()))
    return 0


def _average(args) -> int:
    from ..train.checkpoint import average_weights

    print(average_weights(args.weights, args.out))
    return 0


def _pretrain(args) -> int:
    from ..train.pretrain import Pretrainer

    config = _train_config(args)
    source = DataSource.resolve(args.data_root)
    trainer = Pretrainer(config, args.out, source, resume=args.resume, force=args.force, progress=not args.quiet,
                         init=args.init)
    print(json.dumps(trainer.train()))
    return 0


def _needs_goals(args, agents) -> None:
    """The test split hides its goals: nothing that reads them (the oracle, a score) can run on it."""
    if args.split == "test" and "shortest" in agents:
        raise ValueError("--split test: the shortest-path agent needs each episode's goal, which the test split "
                         "hides")


def _run(args) -> int:
    from ..data.io import write_json_atomic
    from ..env.tasks import fixed_sample
    from ..eval.runner import run_agent

    _needs_goals(args, [args.agent])
    source, graphs = _context(args)
    episodes = fixed_sample(load_task(args.dataset, args.split, source, graphs), args.episodes)
    agent = _factory(args, source, graphs).make(args.agent)
    trajectories = run_agent(agent, episodes, graphs, max_steps=args.max_steps, progress=not args.quiet)
    write_json_atomic(args.out, trajectories)
    print(f"wrote {len(trajectories)} trajectories to {args.out}")
    from ..agents.base import Wrapper
    from ..agents.neural import NeuralPolicy
    from ..agents.recovery_agent import RecoveryAgent

    policy = agent.policy if isinstance(agent, Wrapper) else None
    if isinstance(policy, NeuralPolicy):  # a planner: say which prior it ran with, as the switch's settings below
        beta = policy.opening_prior
        saved = "opening_prior" not in dict(args.planner) and beta
        print(f"planner: opening prior {float(beta)}" + (f" (saved in {settings_file(args.checkpoint, 'policy')})"
                                                         if saved else ""))
    if isinstance(agent, RecoveryAgent):
        config, logs = agent.config, agent.logs
        print(f"recovery: c_thresh {config.confidence_threshold}, switch reads {config.switch_candidates} candidates, "
              f"cap {config.max_explorations}, cooldown {config.cooldown}, free routes {config.free_routes}")
        fired = sum(1 for log in logs.values() if log.explorations)
        print(f"recovery: the switch fired {sum(log.explorations for log in logs.values())} times, "
              f"in {fired} of {len(logs)} episodes")
    return 0


def _evaluate(args) -> int:
    from ..eval.evaluate import evaluate, load_predictions
    from ..experiments.tables import markdown_table

    source, graphs = _context(args)
    episodes = load_task(args.dataset, args.split, source, graphs)
    report = evaluate(load_predictions(args.predictions), episodes, graphs, where=str(args.predictions),
                      require_all=args.require_all, allow_jumps=args.allow_jumps, spl_reference=args.spl_reference)
    if report.missing:
        print(f"note: {len(report.missing)} of {len(episodes)} episodes have no prediction "
              f"(first: {report.missing[0]}); metrics are over the {report.summary['episodes']} predicted",
              file=sys.stderr)
    if args.json:
        print(json.dumps({k: round(v, 4) if isinstance(v, float) else v for k, v in report.summary.items()},
                         allow_nan=False))
    else:
        print(markdown_table({args.predictions.name: report.summary}, f"{args.dataset.upper()} {args.split}"))
    return 0


def _compared_agents(args) -> list[str]:
    """The agents asked for, or every one (those that need a planner only with --checkpoint)."""
    return args.agents or [a for a in COMPARED if args.checkpoint or a not in NEEDS_CHECKPOINT]


def _compare(args) -> int:
    from ..data.io import write_json_atomic
    from ..env.tasks import fixed_sample
    from ..experiments.tables import compare_agents, markdown_table

    names = _compared_agents(args)
    _needs_goals(args, names)
    source, graphs = _context(args)
    episodes = fixed_sample(load_task(args.dataset, args.split, source, graphs), args.episodes)
    factory = _factory(args, source, graphs)
    agents = [factory.make(name) for name in names]
    rows = compare_agents(agents, episodes, graphs, max_steps=args.max_steps, progress=not args.quiet)
    print(markdown_table(rows, f"{args.dataset.upper()} {args.split}"))
    if args.json:
        write_json_atomic(args.json, rows, indent=2)
    return 0


def _version() -> str:
    from .. import __version__

    return __version__
