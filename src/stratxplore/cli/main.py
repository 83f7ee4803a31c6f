"""The ``stratxplore`` command: argument parsing only, the work is done by the layers below."""

import argparse
import json
import os
import signal
import sys
import threading
from contextlib import ExitStack
from dataclasses import replace
from pathlib import Path

from ..agents.factory import AGENTS as COMPARED
from ..agents.factory import NEEDS_CHECKPOINT, AgentFactory, AgentOptions
from ..data.check import check_data
from ..data.errors import DataError
from ..data.io import exclusive
from ..data.r2r import R2R_SPLITS
from ..data.source import DATA_ROOT_ENV, DataSource
from ..env.graph import GraphStore
from ..env.tasks import DATASETS, STEP_LIMIT, load_task
from ..eval.metrics import SPL_REFERENCES
from ..features.embeddings import EMBEDDINGS
from ..recovery.config import FRONTIER_CHOICES
from .options import (
    Distinct,
    Parser,
    count,
    count_or_none,
    device,
    existing_folder,
    finite_float,
    non_negative,
    non_negative_or_none,
    output_file,
    output_folder,
    output_stem,
    positive_int,
    probability,
    probability_or_none,
    readable_file,
    seed,
)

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
    if getattr(args, "max_steps", 0) is None:  # the task's step limit where none was given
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
    p.add_argument("--seed", type=seed, default=0, help="seed of the random agent and of calibration sampling")
    p.add_argument("--max-steps", type=positive_int, help=STEP_HELP)
    p.add_argument("--episodes", type=positive_int, help="a fixed random sample of the split (default: all of it)")
    p.add_argument("--recovery", action="store_true", help="wrap the agent's policy with the recovery module")
    p.add_argument("--released-variant", action="store_true",
                   help="recovery with every difference of the authors' released code (docs/recovery.md)")
    p.add_argument("--embedding", choices=EMBEDDINGS, default="minilm", help="object/landmark embedding")
    _planner_args(p)
    _switch_args(p)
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
                       help="override config fields, e.g. epochs=2 model.hidden=128")
        p.add_argument("--init", type=readable_file, help="start from this checkpoint's weights (e.g. pre-training's)")
        p.add_argument("--released-variant", action="store_true",
                       help="the authors' released code's training targets: the softmax confidence target and the "
                            "swapped deviation labels (docs/recovery.md)")
        p.set_defaults(func=_train if name == "train" else _pretrain, outputs=("out",))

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

    study = sub.add_parser("study", help="studies that write a table (Markdown and JSON)")
    study_sub = study.add_subparsers(metavar="STUDY")
    p = study_sub.add_parser("recovery", parents=[common],
                             help="the heuristic policy with and without recovery (its chosen switch, or the flags'): "
                                  "metrics, switch rate, helped/hurt")
    p.add_argument("--splits", nargs="+", default=["val_seen", "val_unseen"], choices=["val_seen", "val_unseen"])
    p.add_argument("--embedding", choices=EMBEDDINGS, default="minilm")
    p.add_argument("--released-variant", action="store_true")
    p.add_argument("--max-steps", type=positive_int, help=STEP_HELP)
    p.add_argument("--seed", type=seed, default=0, help="seed of the calibration sample")
    p.add_argument("--out", type=output_stem, help="writes OUT.md and OUT.json (default: results/recovery_study, or "
                                            "results/recovery_calibration with --calibrate)")
    p.add_argument("--calibrate", action="store_true",
                   help="the planner of --checkpoint wrapped by recovery: pick c_thresh on val_seen (a grid; by SR, "
                        "then SPL), report val_unseen at it, and save it beside the checkpoint for `run`; without "
                        "--checkpoint, the heuristic's switch (candidates, frontier choice, free routes, c_thresh), "
                        "checked against HEURISTIC_SWITCH")
    p.add_argument("--thresholds", type=probability, nargs="+", help="the calibration grid (default: 0, 0.1, ..., 0.9)")
    p.add_argument("--spl-tolerance", type=non_negative_or_none, default="2", metavar="X|none",
                   help="choose only among thresholds whose val_seen SPL is at most X below the planner alone's "
                        "(default 2; none: by SR alone)")
    p.add_argument("--first", type=positive_int, metavar="N",
                   help="with --calibrate: calibrate on the first N val_seen episodes only, and report the first N of "
                        "val_unseen (a quick look; nothing is saved)")
    p.add_argument("--no-save", dest="save", action="store_false",
                   help="with --calibrate on the whole of val_seen: write the report only, and leave the switch "
                        "saved beside the checkpoint as it is (a look at another frontier choice)")
    p.add_argument("--unseen-episodes", type=positive_int,
                   help="report val_unseen on a fixed random sample of N episodes "
                        "(default: all of it; R4R val_unseen has 45,234)")
    p.add_argument("--frontier-train-episodes", type=positive_int, default=3000, metavar="N",
                   help="with --frontier-choice learned: fit the frontier scorer on the explorations of a fixed "
                        "sample of N train instructions (checked on 300 val_seen ones), then calibrate with it")
    p.add_argument("--dataset", choices=DATASETS, default="r2r")
    _planner_args(p)
    _switch_args(p)
    p.set_defaults(func=_study_recovery, outputs=("out",))
    p = study_sub.add_parser("kidnap", parents=[common],
                             help="relocate each agent once mid-episode (Visited, Guiding, 3-hop, Close; Table III)")
    p.add_argument("--split", default="val_unseen", choices=["val_seen", "val_unseen"])
    p.add_argument("--seeds", type=seed, nargs="+", default=[0, 1, 2], action=Distinct)
    p.add_argument("--scenarios", nargs="+", default=None, metavar="SCENARIO",
                   help="visited, guiding, 3-hop, close (default: all four)")
    p.add_argument("--agents", nargs="+", default=["heuristic", "heuristic+recovery", "neural", "stratxplore"],
                   choices=["heuristic", "heuristic+recovery", "neural", "stratxplore"])
    p.add_argument("--episodes", type=positive_int, help="a fixed random sample of the split (default: all of it)")
    p.add_argument("--radius", type=non_negative, default=3.0, help="Close: metres from the reference path")
    p.add_argument("--embedding", choices=EMBEDDINGS, default="minilm")
    p.add_argument("--max-steps", type=positive_int, default=15)
    p.add_argument("--seed", type=seed, default=0, help="seed of the heuristic's calibration sample")
    p.add_argument("--out", type=output_folder, default="results",
                   help="writes OUT/kidnap.md, OUT/kidnap.json and OUT/kidnap/<agent>_<scenario>_seed<N>.json")
    _planner_args(p)
    _switch_args(p)
    p.set_defaults(func=_study_kidnap, outputs=("out",))
    for dataset, table in (("r2r", "I"), ("r4r", "II")):
        p = study_sub.add_parser(dataset, parents=[common], help=f"every agent on both val splits of "
                                 f"{dataset.upper()}, beside the paper's Table {table} (results/{dataset}.md)")
        p.add_argument("--splits", nargs="+", default=["val_seen", "val_unseen"], choices=["val_seen", "val_unseen"])
        p.add_argument("--agents", nargs="+", choices=COMPARED, help="default: all of them")
        p.add_argument("--episodes", type=positive_int, default=None if dataset == "r2r" else 1000,
                       help="a fixed random sample of each split" + (" (default: all of it)" if dataset == "r2r" else
                            " (default: 1000; R4R val_unseen has 45,234)"))
        p.add_argument("--max-steps", type=positive_int, default=STEP_LIMIT[dataset],
                       help="actions before an episode is stopped")
        p.add_argument("--seed", type=seed, default=0, help="seed of the heuristic's calibration sample")
        p.add_argument("--embedding", choices=EMBEDDINGS, default="minilm", help="for the heuristic agents")
        p.add_argument("--out", type=output_stem, default=f"results/{dataset}", help="writes OUT.md and OUT.json")
        _planner_args(p)
        _switch_args(p)
        p.set_defaults(func=_study_task, dataset=dataset, outputs=("out",))
    p = study_sub.add_parser("ablations", parents=[common],
                             help="upper bounds and ablations of recovery around the planner and the heuristic")
    p.add_argument("--splits", nargs="+", default=["val_seen", "val_unseen"], choices=["val_seen", "val_unseen"])
    p.add_argument("--agents", nargs="+", default=["neural", "heuristic"], choices=["neural", "heuristic"],
                   help="the policies recovery wraps (neural needs --checkpoint)")
    p.add_argument("--episodes", type=positive_int, help="a fixed random sample of each split (default: all of it)")
    p.add_argument("--embedding", choices=EMBEDDINGS, default="minilm")
    p.add_argument("--max-steps", type=positive_int, default=15)
    p.add_argument("--seed", type=seed, default=0, help="seed of the heuristic's calibration sample")
    p.add_argument("--out", type=output_stem, default="results/ablations", help="writes OUT.md and OUT.json")
    _planner_args(p)
    _switch_args(p)
    p.set_defaults(func=_study_ablations, outputs=("out",))
    for name, helptext in (("planner", "teacher-forced accuracy by step and direction, the left/right swap test, "
                                       "when the planner stops"),
                           ("confidence", "the recovery confidence as a detector of being on course: ROC AUC, "
                                          "reliability, shares below thresholds, the F1-best threshold")):
        p = study_sub.add_parser(name, parents=[common], help=helptext)
        p.add_argument("--checkpoint", type=readable_file, required=True)
        p.add_argument("--split", required=True, choices=[s for s in R2R_SPLITS if s != "test"])
        p.add_argument("--episodes", type=positive_int, help="a fixed random sample of the split (default: all of it)")
        p.add_argument("--max-steps", type=positive_int, default=15)
        p.add_argument("--json", type=output_file, help="also write the figures as JSON here")
        p.add_argument("--device", type=device, default="cpu")
        _inference_args(p)
        if name == "planner":
            p.add_argument("--train-episodes", type=positive_int, default=200, help="the train sample's size")
        else:
            p.add_argument("--png", type=output_file, help="draw the reliability curve here")
        p.set_defaults(func=_study_planner if name == "planner" else _study_confidence,
                       outputs=("json", "png"))
    study.set_defaults(func=lambda a: study.print_help() or 2)

    p = sub.add_parser("compare", parents=[common], help="run the baseline agents on a split and print a metrics table")
    _task_args(p, default_split="val_unseen")
    p.add_argument("--agents", nargs="+", choices=COMPARED,
                   help="default: all of them (neural and stratxplore when --checkpoint is given)")
    _planner_args(p)
    p.add_argument("--seed", type=seed, default=0)
    p.add_argument("--embedding", choices=EMBEDDINGS, default="minilm", help="for the heuristic agents")
    p.add_argument("--max-steps", type=positive_int, help=STEP_HELP)
    p.add_argument("--episodes", type=positive_int, help="a fixed random sample of the split (default: all of it)")
    p.add_argument("--json", type=output_file, help="also write the table as JSON here")
    _switch_args(p)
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
    p.add_argument("--results", type=existing_folder, default="results", help="where the tables (*.md) and runs are")
    p.add_argument("--neural", type=readable_file,
                   help="the planner's predictions (default: RESULTS/default/neural_SPLIT.json)")
    p.add_argument("--stratxplore", type=readable_file,
                   help="the wrapped planner's (default: RESULTS/default/stratxplore_SPLIT.json)")
    p.add_argument("--kidnap", type=readable_file,
                   help="kidnapped trajectories (default: RESULTS/kidnap/stratxplore_close_"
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
    kidnap = args.kidnap or args.results / "kidnap" / "stratxplore_close_seed0.json"
    kidnapped = load_checked(kidnap, episodes, graphs) if args.kidnap or kidnap.is_file() else []
    categories = categorise(episodes, graphs, load_checked(neural, episodes, graphs),
                            load_checked(wrapped, episodes, graphs), kidnapped)
    names = sorted(args.results.glob("*.md"), key=lambda p: (p.name != "README.md", p.name))
    tables = {p.name: p.read_text() for p in names}
    page = write_report(args.out, tables, episodes, graphs, categories, args.per_category)
    print(f"wrote {page} ({sum(min(args.per_category, len(v)) for v in categories.values())} pictures)")
    return 0


def _mattersim_path(args) -> int:
    from ..mattersim import shim_path

    print(shim_path())
    return 0


def _planner_args(p):
    p.add_argument("--checkpoint", type=readable_file, help="trained planner for the neural and stratxplore agents")
    p.add_argument("--features", type=readable_file,
                   help="HDF5 view features in the DUET layout (keys {scan}_{viewpoint}, "
                        "(36, D)) for the planner, instead of the object features")
    p.add_argument("--device", type=device, default="cpu", help="cpu, or cuda / cuda:N")
    p.add_argument("--stop-at-best", action="store_true",
                   help="DUET's end: an episode that reaches --max-steps ends at the visited node where the planner's "
                        "stop probability was highest")
    _inference_args(p)


def _inference_args(p):
    p.add_argument("--mirror-ensemble", action="store_true",
                   help="score each step as it is and reflected left to right (left/right swapped in the "
                        "instruction), averaged: a second pass per step")
    p.add_argument("--opening-prior", type=non_negative, default=None, metavar="BETA",
                   help="at the first step, multiply the planner's probability of each candidate by "
                        "exp(BETA cos(its heading - the heading the instruction's opening names)), where the "
                        "opening names one (\"turn left\", \"turn around\", \"walk straight\"...); 0: none; "
                        "default: the BETA chosen on val_seen and saved beside the checkpoint (<name>.policy.json), "
                        "0 if none was")


def _switch_args(p):
    g = p.add_argument_group("recovery switch", "default: the one chosen on val_seen by `study recovery "
                                                "--calibrate` (stratxplore: saved beside its checkpoint; "
                                                "heuristic+recovery: HEURISTIC_SWITCH); these flags override it")
    g.add_argument("--paper-switch", action="store_true",
                   help="start from the paper's switch (c_thresh 0.5 over every candidate, the best S) instead")
    g.add_argument("--confidence-threshold", type=probability, help="c_thresh: explore when every S_conf is below it")
    g.add_argument("--switch-candidates", choices=("all", "unvisited"), help="whose S_conf the test reads")
    g.add_argument("--max-explorations", type=count_or_none, default=argparse.SUPPRESS, metavar="N|none",
                   help="explorations per episode")
    g.add_argument("--cooldown", type=count, help="steps after an exploration in which the switch does not fire")
    g.add_argument("--free-routes", action=argparse.BooleanOptionalAction, default=None,
                   help="routes to frontiers are not charged to the policy's move budget")
    g.add_argument("--frontier-choice", choices=FRONTIER_CHOICES,
                   help="where to explore: the paper's best S (score), the frontier given the highest S_conf "
                        "when it was last a candidate (confidence), the one the planner scores highest over its "
                        "whole map when the switch fires (planner), or a learned score (learned: `study recovery "
                        "--calibrate` fits it); random and nearest are ablations")
    g.add_argument("--stop-threshold", type=probability,
                   help="not the paper's: where the switch fires and the planner's stop probability is at least "
                        "this, stop instead of exploring")
    g.add_argument("--relocated-threshold", type=probability_or_none, default=argparse.SUPPRESS, metavar="C|none",
                   help="not the paper's: c_thresh once the agent finds itself where its last move did not take "
                        "it (relocated: a kidnapping), for the rest of the episode; none: c_thresh as before")
    g.add_argument("--relocated-stop-threshold", type=probability_or_none, default=argparse.SUPPRESS,
                   metavar="P|none",
                   help="not the paper's: --stop-threshold once the agent was relocated; none: as before")
    g.add_argument("--relocated-explores", action=argparse.BooleanOptionalAction, default=None,
                   help="not the paper's: once the agent was relocated, where the switch fires and does not stop, "
                        "it explores (the default), or the planner acts (--no-relocated-explores)")
    g.add_argument("--relocated-return-steps", type=count, metavar="N",
                   help="not the paper's: once the agent was relocated, walk back to where its last move should "
                        "have taken it, by its known route, else by at most N moves toward it in a straight line "
                        "until it knows one, and go on as before the relocation; 0: do not (the default)")
    g.add_argument("--relocated-return-threshold", type=probability, metavar="C",
                   help="not the paper's: walk back only where every candidate's S_conf at the landing is below C "
                        "(the default 1.0: wherever one is below 1)")


# Switch options whose "none" means None (no cap, as before the relocation): absent from ``args`` when not given.
NULLABLE = ("max_explorations", "relocated_threshold", "relocated_stop_threshold")


def _switch_overrides(args) -> dict:
    from ..agents.recovery_agent import SWITCH_FIELDS

    return {name: getattr(args, name) for name in SWITCH_FIELDS
            if (hasattr(args, name) if name in NULLABLE else getattr(args, name, None) is not None)}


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


def _data_encode(args) -> int:
    from ..data.io import write_json_atomic
    from ..data.r2r import load_r2r, r2r_file
    from ..data.tokenizer import WordPieceTokenizer, encode_split

    source = DataSource.resolve(args.data_root)
    load_r2r(source, args.split)  # validates every record before any is written
    records = source.read_json(r2r_file(args.split))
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
    from ..recovery import RecoveryConfig

    released = getattr(args, "released_variant", False)
    return AgentFactory(source, graphs, AgentOptions(
        seed=args.seed, embedding=args.embedding, checkpoint=getattr(args, "checkpoint", None),
        features=getattr(args, "features", None), device=getattr(args, "device", "cpu"),
        recovery=getattr(args, "recovery", False),
        step_limit=args.max_steps if getattr(args, "stop_at_best", False) else None,
        mirror_ensemble=getattr(args, "mirror_ensemble", False), opening_prior=getattr(args, "opening_prior", None),
        recovery_config=RecoveryConfig.released() if released else RecoveryConfig(),
        chosen_switch=not getattr(args, "paper_switch", False), dataset=getattr(args, "dataset", "r2r"),
        recovery_overrides=_switch_overrides(args)))


def _train_config(args):
    from ..train.config import load_config, with_overrides

    released = ["confidence_target=softmax", "deviation_labels=swapped"] if args.released_variant else []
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
    from ..agents.neural import NeuralPolicy, policy_settings_path
    from ..agents.recovery_agent import RecoveryAgent

    policy = agent.policy if isinstance(agent, Wrapper) else None
    if isinstance(policy, NeuralPolicy):  # a planner: say which prior it ran with, as the switch's settings below
        beta = policy.opening_prior
        saved = args.opening_prior is None and beta
        print(f"planner: opening prior {float(beta)}" + (f" (saved in {policy_settings_path(args.checkpoint)})"
                                                         if saved else ""))
    if isinstance(agent, RecoveryAgent):
        config, logs = agent.config, agent.logs
        print(f"recovery: c_thresh {config.confidence_threshold}, switch reads {config.switch_candidates} candidates, "
              f"cap {config.max_explorations}, cooldown {config.cooldown}, free routes {config.free_routes}")
        fired = sum(1 for log in logs.values() if log.explorations)
        print(f"recovery: the switch fired {sum(log.explorations for log in logs.values())} times, "
              f"in {fired} of {len(logs)} episodes")
    return 0


def _study_recovery(args) -> int:
    from dataclasses import asdict

    from ..data.io import atomic_write, write_json_atomic
    from ..experiments.recovery_study import recovery_study, study_markdown

    source, graphs = _context(args)
    factory = _factory(args, source, graphs)
    if args.calibrate:
        return _calibrate_recovery(args, source, graphs, factory)
    args.out = args.out or Path("results/recovery_study")
    observations, heuristic = factory.observations(), factory.heuristic_config()
    config = factory.recovery_config("heuristic")
    results = {split: recovery_study(load_task(args.dataset, split, source, graphs), graphs, observations, heuristic,
                                     config, args.max_steps, progress=not args.quiet)
               for split in args.splits}
    table = study_markdown(results)
    print(table)
    write_json_atomic(args.out.with_suffix(".json"), {"heuristic": heuristic.__dict__, "recovery": asdict(config),
                                                      "results": results}, indent=2)
    atomic_write(args.out.with_suffix(".md"), lambda f: f.write(table + "\n"))
    return 0


def _calibrate_recovery(args, source, graphs, factory) -> int:
    from ..agents.recovery_agent import load_recovery_settings, save_recovery_settings, split_settings, switch_settings
    from ..data.io import atomic_write, write_json_atomic
    from ..env.tasks import fixed_sample
    from ..experiments.recovery_study import (
        CALIBRATION_GRID,
        calibrate_threshold,
        calibration_markdown,
        wrapped_run,
    )

    if args.checkpoint is None:
        return _calibrate_heuristic_switch(args, source, graphs, factory)
    policy = factory.neural_policy()
    # The paper's switch with the flags given, and the settings after a relocation saved beside the checkpoint
    # (chosen on kidnaps by results/kidnap_relocated_sweep.sh; no calibration episode is relocated).
    relocation = split_settings({**load_recovery_settings(args.checkpoint), **factory.options.recovery_overrides})[1]
    base = factory.recovery_config(None)
    seen = load_task(args.dataset, "val_seen", source, graphs)[:args.first]
    scorer = None
    if base.frontier_choice == "learned" and base.frontier_weights is None:
        from ..experiments.frontier_learning import fit_frontier_scorer

        train = fixed_sample(load_task(args.dataset, "train", source, graphs), args.frontier_train_episodes)
        base, scorer = fit_frontier_scorer(policy, policy.observations, base, train, fixed_sample(seen, 300), graphs,
                                           args.max_steps, progress=not args.quiet)
        held = scorer["held_out"]
        print(f"frontier scorer: picks the frontier closest to the goal in {held['learned']['picks_closest']:.1%} of "
              f"{held['decisions']} held-out val_seen explorations (the paper's S {held['score']['picks_closest']:.1%}"
              f", the nearest {held['nearest']['picks_closest']:.1%}, the planner "
              f"{held['planner']['picks_closest']:.1%})")
    result = calibrate_threshold(policy, policy.observations, base, seen, graphs, args.thresholds or CALIBRATION_GRID,
                                 args.max_steps, progress=not args.quiet,
                                 spl_tolerance=args.spl_tolerance)
    chosen = replace(base, confidence_threshold=result["chosen"])
    if result["off"]:
        chosen = replace(chosen, switch_candidates="all")  # c_thresh 0 over every candidate never fires
    switch = switch_settings(chosen, relocation)
    unseen = fixed_sample(load_task(args.dataset, "val_unseen", source, graphs)[:args.first], args.unseen_episodes)
    alone = replace(chosen, confidence_threshold=0.0, switch_candidates="all")  # never fires
    report = [{"row": label, "confidence_threshold": config.confidence_threshold,
               **wrapped_run(policy, policy.observations, config, unseen, graphs, args.max_steps,
                             progress=not args.quiet)}
              for label, config in (("the planner alone", alone), ("chosen", chosen))]
    result.update(dataset=args.dataset, chosen_on="val_seen", reported_on="val_unseen", report=report, switch=switch,
                  checkpoint=str(args.checkpoint), episodes=args.first, unseen_episodes=len(unseen),
                  max_steps=args.max_steps, **({"frontier_scorer": scorer} if scorer else {}))
    table = calibration_markdown(result)
    print(table)
    out = args.out or Path("results/recovery_calibration")
    write_json_atomic(out.with_suffix(".json"), result, indent=2)
    atomic_write(out.with_suffix(".md"), lambda f: f.write(table + "\n"))
    if saves_switch(args):
        saved = save_recovery_settings(args.checkpoint, chosen, relocation, chosen_on="val_seen", by=result["by"],
                                       grid=result["grid"], **({"frontier_scorer": scorer} if scorer else {}))
        print(f"saved the switch settings to {saved}; `run --agent stratxplore --checkpoint ...` uses them")
    return 0


def saves_switch(args) -> bool:
    """Whether a planner's calibration saves its choice beside the checkpoint: only when it was chosen on the whole
    of val_seen (not a quick look on ``--first``), and not told ``--no-save``."""
    return args.first is None and args.save


def _calibrate_heuristic_switch(args, source, graphs, factory) -> int:
    from ..agents.heuristic import HEURISTIC_SWITCH
    from ..data.io import atomic_write, write_json_atomic
    from ..env.tasks import fixed_sample
    from ..experiments.recovery_study import CALIBRATION_GRID, calibrate_heuristic_switch, switch_calibration_markdown
    from ..recovery import RecoveryConfig

    seen = load_task(args.dataset, "val_seen", source, graphs)[:args.first]
    unseen = fixed_sample(load_task(args.dataset, "val_unseen", source, graphs)[:args.first], args.unseen_episodes)
    result = calibrate_heuristic_switch(
        factory.make("heuristic").policy, factory.observations(), factory.recovery_config(None), seen, unseen, graphs,
        args.thresholds or CALIBRATION_GRID, args.max_steps, progress=not args.quiet,
        spl_tolerance=args.spl_tolerance)
    result.update(dataset=args.dataset, episodes=args.first, max_steps=args.max_steps)
    table = switch_calibration_markdown(result)
    print(table)
    out = args.out or Path("results/recovery_calibration_heuristic" + ("" if args.dataset == "r2r" else
                                                                         f"_{args.dataset}"))
    write_json_atomic(out.with_suffix(".json"), result, indent=2)
    atomic_write(out.with_suffix(".md"), lambda f: f.write(table + "\n"))
    default = HEURISTIC_SWITCH[args.dataset]
    same = RecoveryConfig(**default) == RecoveryConfig(**result["switch"])
    print(f"HEURISTIC_SWITCH[{args.dataset!r}] (agents/heuristic.py), which heuristic+recovery runs, "
          + ("is this choice" if same else f"differs from this choice: it holds {dict(default)}"))
    return 0


def _study_kidnap(args) -> int:
    from ..data.io import atomic_write, write_json_atomic
    from ..experiments.kidnap import SCENARIOS, kidnap_markdown, kidnap_study
    from ..experiments.step_log import split_sample

    scenarios = args.scenarios or list(SCENARIOS)
    unknown = set(scenarios) - set(SCENARIOS)
    if unknown:
        raise ValueError(f"unknown scenarios {sorted(unknown)} (known: {', '.join(SCENARIOS)})")
    source, graphs = _context(args)
    factory = _factory(args, source, graphs)
    episodes = split_sample(source, graphs, args.split, args.episodes)
    agents = {name: factory.make(name) for name in args.agents}
    folder = args.out / "kidnap"

    def save(agent, scenario, seed, trajectories):
        write_json_atomic(folder / f"{agent.replace('+', '_')}_{scenario}_seed{seed}.json", trajectories)

    results = kidnap_study({name: (lambda a=agent: a) for name, agent in agents.items()}, episodes, graphs,
                           scenarios, args.seeds, args.max_steps, args.radius, progress=not args.quiet, save=save)
    table = kidnap_markdown(results, args.split, args.seeds)
    print(table)
    write_json_atomic(args.out / "kidnap.json", {"split": args.split, "episodes": len(episodes), "seeds": args.seeds,
                                                 "checkpoint": str(args.checkpoint), "results": results}, indent=2)
    atomic_write(args.out / "kidnap.md", lambda f: f.write(table + "\n"))
    return 0


def _study_task(args) -> int:
    from ..data.io import atomic_write, write_json_atomic
    from ..env.tasks import fixed_sample
    from ..experiments.paper import TABLE_I
    from ..experiments.tables import compare_agents, task_markdown

    source, graphs = _context(args)
    factory = _factory(args, source, graphs)
    names = _compared_agents(args)
    results, sizes = {}, {}
    for split in args.splits:
        episodes = load_task(args.dataset, split, source, graphs)
        sizes[split] = len(episodes)
        results[split] = compare_agents([factory.make(name) for name in names], fixed_sample(episodes, args.episodes),
                                        graphs, max_steps=args.max_steps, progress=not args.quiet)
    table = task_markdown(args.dataset, results, sizes, args.max_steps, TABLE_I if args.dataset == "r2r" else None)
    print(table)
    write_json_atomic(args.out.with_suffix(".json"), {"dataset": args.dataset, "checkpoint": str(args.checkpoint),
                                                      "max_steps": args.max_steps, "split_sizes": sizes,
                                                      "results": results}, indent=2)
    atomic_write(args.out.with_suffix(".md"), lambda f: f.write(table + "\n"))
    return 0


def _study_ablations(args) -> int:
    from dataclasses import asdict

    from ..data.io import atomic_write, write_json_atomic
    from ..experiments.ablations import ablations_markdown, run_ablations
    from ..experiments.step_log import split_sample

    source, graphs = _context(args)
    factory = _factory(args, source, graphs)
    if "neural" in args.agents and args.checkpoint is None:
        raise ValueError("the neural planner's ablations need --checkpoint (or --agents heuristic)")
    episodes = {split: split_sample(source, graphs, split, args.episodes) for split in args.splits}
    results, bases = {}, {}
    for name in args.agents:
        if name == "neural":
            policy = factory.neural_policy()
            observations, base = policy.observations, factory.recovery_config("neural")
        else:
            # Around the paper's switch, not HEURISTIC_SWITCH: that one explores only out of dead ends (13% of the
            # val_seen sample), so every row but never and always ran the same explorations (SR 21.75 to 22.00) and
            # no bound showed.
            policy = factory.make("heuristic").policy
            observations, base = factory.observations(), factory.recovery_config(None)
        bases[name] = asdict(base)
        results[name] = {split: run_ablations(policy, observations, base, eps, graphs, args.max_steps,
                                              progress=not args.quiet, whole_map=name == "neural")
                         for split, eps in episodes.items()}
    table = ablations_markdown(results, {split: len(eps) for split, eps in episodes.items()})
    print(table)
    write_json_atomic(args.out.with_suffix(".json"), {"checkpoint": str(args.checkpoint), "episodes": args.episodes,
                                                      "base": bases, "results": results}, indent=2)
    atomic_write(args.out.with_suffix(".md"), lambda f: f.write(table + "\n"))
    return 0


def _study_planner(args) -> int:
    from ..data.io import write_json_atomic
    from ..experiments.planner_study import planner_summary, run_planner_study

    source, graphs = _context(args)
    result = run_planner_study(args.checkpoint, args.split, source, graphs, episodes=args.episodes,
                               train_episodes=args.train_episodes, max_steps=args.max_steps, device=args.device,
                               mirror_ensemble=args.mirror_ensemble, opening_prior=args.opening_prior,
                               progress=not args.quiet)
    print(planner_summary(result, args.split))
    if args.json:
        write_json_atomic(args.json, result, indent=2)
    return 0


def _study_confidence(args) -> int:
    from ..data.io import write_json_atomic
    from ..experiments.confidence_study import confidence_summary, reliability_png, run_confidence_study

    source, graphs = _context(args)
    result = run_confidence_study(args.checkpoint, args.split, source, graphs, episodes=args.episodes,
                                  max_steps=args.max_steps, device=args.device,
                                  mirror_ensemble=args.mirror_ensemble, opening_prior=args.opening_prior,
                                  progress=not args.quiet)
    title = f"Recovery confidence on {args.split}"
    print(confidence_summary(result, title))
    if args.json:
        write_json_atomic(args.json, result, indent=2)
    if args.png:
        reliability_png(result, args.png, title)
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
