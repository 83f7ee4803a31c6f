"""``stratxplore study NAME``, one subcommand per registered study, built from the study's dataclass: each field a
flag of its type (a tuple takes several values, a Literal its choices, an Optional the word ``none``, a bool is a
switch), checked as the study checks it before any work starts."""

import argparse
import dataclasses
import types
import typing
from contextlib import nullcontext
from typing import Literal, Union

from ..data.io import exclusive
from ..env.tasks import STEP_LIMIT
from ..experiments import studies  # noqa: F401  (registers the studies)
from ..experiments.study import STUDIES, Study, run_study
from .agents import add_agent_args, agent_options
from .options import Distinct, finite_float, output_folder, whole_number


def add_studies(sub, common: argparse.ArgumentParser) -> None:
    for name, cls in STUDIES.items():
        p = sub.add_parser(name, parents=[common], help=cls.help)
        hints = typing.get_type_hints(cls)
        for field in dataclasses.fields(cls):
            if field.name != "agents":
                _add_field(p, field, hints[field.name])
        p.add_argument("--out", type=output_folder,
                       help="writes OUT/table.md and OUT/result.json" + (f" (default: {cls.default_out})"
                                                                         if cls.default_out else ""))
        add_agent_args(p, cls.uses, cls.reads_saved_switch)
        p.set_defaults(func=_run, study=cls, parser=p)


def flag(field: dataclasses.Field) -> str:
    return field.metadata.get("flag") or "--" + field.name.replace("_", "-")


def _add_field(p: argparse.ArgumentParser, field: dataclasses.Field, hint) -> None:
    meta, kwargs = field.metadata, {"dest": field.name, "default": field.default}
    if hint is bool:
        kwargs["action"] = argparse.BooleanOptionalAction if field.default else "store_true"
    else:
        nullable, hint = _optional(hint)
        if typing.get_origin(hint) is tuple:
            kwargs["nargs"] = "+"
            hint = typing.get_args(hint)[0]
            if meta.get("distinct"):
                kwargs["action"] = Distinct
        if typing.get_origin(hint) is Literal:
            kwargs["choices"] = typing.get_args(hint)
        else:
            kwargs["type"] = _parser(hint, nullable and "nargs" not in kwargs)
        kwargs["metavar"] = meta.get("metavar")
    shown = field.default if not isinstance(field.default, tuple) else " ".join(map(str, field.default))
    kwargs["help"] = meta.get("help", "") + ("" if field.default in (None, False, True) else f" (default: {shown})")
    p.add_argument(flag(field), **kwargs)


def _optional(hint):
    """(whether None is allowed, the type without it)."""
    if typing.get_origin(hint) in (Union, types.UnionType) and type(None) in typing.get_args(hint):
        rest = [a for a in typing.get_args(hint) if a is not type(None)]
        return True, rest[0]
    return False, hint


def _parser(hint, nullable: bool):
    parse = {int: whole_number, float: finite_float}.get(hint, str)
    if not nullable:
        return parse
    return lambda text: None if text == "none" else parse(text)


def build(args: argparse.Namespace) -> Study:
    """The study the command line names, checked: a bad value is the parser's one-line error naming its flag."""
    cls = args.study
    names = [f for f in dataclasses.fields(cls) if f.name != "agents"]
    values = {f.name: tuple(v) if isinstance(v := getattr(args, f.name), list) else v for f in names}
    dataset = values.get("dataset", getattr(cls, "dataset", "r2r"))
    steps = values.get("max_steps") or STEP_LIMIT[dataset]
    try:
        return cls(**values, agents=agent_options(args, dataset, steps))
    except ValueError as err:
        field = next((f for f in names if str(err).startswith(f.name + " ")), None)
        if field is None:
            args.parser.error(str(err))
        args.parser.error(f"argument {flag(field)}: {str(err)[len(field.name) + 1:]}")


def _run(args) -> int:
    from ..data.source import DataSource
    from ..env.graph import GraphStore

    study = args.built  # by ``build``, when the command line was parsed
    out = study.out(args.out)
    source = DataSource.resolve(args.data_root)
    with exclusive(out) if out is not None else nullcontext():
        _, table = run_study(study, source, GraphStore(source), out, progress=not args.quiet)
    print(table)
    return 0
