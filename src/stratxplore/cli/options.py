"""The CLI's option types: every value is checked when the command line is parsed, before any work starts, and a
bad one is one line naming the option (argparse adds the name to the ``ArgumentTypeError``'s sentence)."""

import argparse
import math
import os
from pathlib import Path

import yaml

from ..data.fields import finite32
from ..train.config import DEVICE


class Parser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line: the command, the option and what is wrong, then where to
    read more (argparse's own prints the usage first, which pushes the error off a small terminal)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _checked(parse, ok, what: str):
    """A type that parses a value with ``parse`` and refuses it unless ``ok(value)``, saying it must be ``what``."""
    def check(text: str):
        value = parse(text)
        if not ok(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return value
    return check


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if math.isnan(value):
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}")
    return value


seed = whole_number = _int
positive_int = _checked(_int, lambda v: v >= 1, "a whole number >= 1")
count = _checked(_int, lambda v: v >= 0, "a whole number >= 0")
finite_float = _checked(_float, finite32, "a finite number")








def readable_file(text: str) -> Path:
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder, not a file")
    if not path.is_file():
        raise argparse.ArgumentTypeError(f"{text}: no such file")
    if not os.access(path, os.R_OK):
        raise argparse.ArgumentTypeError(f"{text}: not readable (permission denied)")
    return path


def existing_folder(text: str) -> Path:
    path = Path(text)
    if not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: no such folder")
    return path


def output_file(text: str) -> Path:
    """A file the command may write: not a folder, in a folder that exists or can be made, and writable."""
    path = Path(text)
    if path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a folder; name a file")
    _writable_parent(path, text)
    if path.exists() and not os.access(path, os.W_OK):
        raise argparse.ArgumentTypeError(f"{text}: not writable (permission denied)")
    return path


def output_folder(text: str) -> Path:
    """A folder the command may write into: an existing writable folder, or one that can be made."""
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise argparse.ArgumentTypeError(f"{text} is a file, not a folder")
    if path.is_dir():
        if not os.access(path, os.W_OK | os.X_OK):
            raise argparse.ArgumentTypeError(f"{text}: not writable (permission denied)")
        return path
    _writable_parent(path, text)
    return path




def device(text: str) -> str:
    """cpu, cuda or cuda:N, and CUDA only where this torch build has a GPU to run on."""
    if not DEVICE.fullmatch(text):
        raise argparse.ArgumentTypeError(f"must be cpu, cuda or cuda:N, got {text!r}")
    if text != "cpu":
        import torch

        if not torch.cuda.is_available():
            raise argparse.ArgumentTypeError(f"{text!r}: CUDA is not available on this machine (this torch "
                                             f"{torch.__version__} sees no GPU); use --device cpu")
        index = int(text.partition(":")[2] or 0)
        if index >= torch.cuda.device_count():
            raise argparse.ArgumentTypeError(f"{text!r}: this machine has {torch.cuda.device_count()} GPU(s)")
    return text


def key_values(known, check):
    """A type for ``KEY=VALUE`` where KEY is one of ``known``: the value read as YAML (``none`` is None), then
    ``check(KEY, value)``, which returns it as its config holds it or raises ValueError saying what is wrong."""
    def parse(text: str):
        key, sep, raw = text.partition("=")
        if not sep or key not in known:
            raise argparse.ArgumentTypeError(f"must be KEY=VALUE with KEY one of {', '.join(known)}, got {text!r}")
        try:
            value = _value(raw)
        except yaml.YAMLError:
            raise argparse.ArgumentTypeError(f"{key}: not a value, got {raw!r}") from None
        try:
            return key, check(key, value)
        except (ValueError, TypeError) as err:
            raise argparse.ArgumentTypeError(str(err)) from None
    return parse


def _value(raw: str):
    """A KEY=VALUE's value: ``none`` is None, a number is a number (YAML reads ``1e-3`` as a string), else YAML."""
    if raw.strip().lower() == "none":
        return None
    for number in (int, float):
        try:
            return number(raw)
        except ValueError:
            pass
    return yaml.safe_load(raw)


class Distinct(argparse.Action):
    """A list option whose values must differ (``--seeds 1 1`` would count a seed twice)."""

    def __call__(self, parser, namespace, values, option_string=None):
        repeated = sorted({v for v in values if values.count(v) > 1}, key=str)
        if repeated:
            parser.error(f"argument {option_string}: {', '.join(map(str, repeated))} given more than once")
        setattr(namespace, self.dest, values)


def _writable_parent(path: Path, text: str) -> None:
    """The nearest existing folder above ``path`` must be a folder we may write in (the rest is made)."""
    parent = path.parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise argparse.ArgumentTypeError(f"{text}: {parent} is a file, not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"{text}: cannot write in {parent} (permission denied)")

