"""Values checked against their dataclass field's type: a settings file, a YAML config or a ``--set`` gives any
JSON value, and a config must not take ``true`` for a threshold, ``7`` for a flag, a string for a count or a NaN for
a weight. Numbers are checked in the type they are used in: a float must be finite as float32 (1e39 is finite as a
Python float, infinite in the model)."""

import dataclasses
import math
import types
import typing
from typing import Literal, Union

import numpy as np

FLOAT32_MAX = float(np.finfo(np.float32).max)
_NOTHING = object()  # fits no type: what _mismatch says of it describes the type


def check_fields(instance, where: str = "") -> None:
    """Raise ValueError naming the first field of the dataclass ``instance`` whose value is not of its annotated
    type (bool, int, float, str, Literal, Optional, tuple, dict, a nested dataclass: checked in its own
    ``__post_init__``). A list given for a tuple field is accepted here; the caller makes it a tuple."""
    hints = typing.get_type_hints(type(instance))
    for field in dataclasses.fields(instance):
        value = getattr(instance, field.name)
        problem = _mismatch(value, hints[field.name])
        if problem is not None:
            raise ValueError(f"{where}{field.name} must be {problem}, got {value!r}")


def check_ranges(instance, where: str = "", at_least_1=(), at_least_0=(), fractions=(), positive=()) -> None:
    """Raise ValueError naming the first of the named fields out of its range (None passes: "not set")."""
    for names, ok, what in ((at_least_1, lambda v: v >= 1, ">= 1"), (at_least_0, lambda v: v >= 0, ">= 0"),
                            (fractions, lambda v: 0 <= v <= 1, "in [0, 1]"), (positive, lambda v: v > 0, "> 0")):
        for name in names:
            value = getattr(instance, name)
            if value is not None and not ok(value):
                raise ValueError(f"{where}{name} must be {what}, got {value!r}")


def finite32(value: float) -> bool:
    """Finite, and still finite once it is a float32."""
    return math.isfinite(value) and abs(value) <= FLOAT32_MAX


def _mismatch(value, hint) -> str | None:
    """None where ``value`` fits ``hint``, else what it must be (for the message)."""
    origin = typing.get_origin(hint)
    if origin in (Union, types.UnionType):
        return _union(value, typing.get_args(hint))
    if origin is Literal:
        args = typing.get_args(hint)
        return None if value in args and type(value) is type(args[0]) else f"one of {', '.join(map(repr, args))}"
    if origin in (tuple, list):
        return _items(value, (typing.get_args(hint) or (typing.Any,))[0])
    if origin is dict:
        return _mapping(value, *typing.get_args(hint))
    if dataclasses.is_dataclass(hint):
        return None if isinstance(value, hint) else f"a {hint.__name__}"
    return _scalar(value, hint)


def _union(value, args) -> str | None:
    if value is None and type(None) in args:
        return None
    problems = [_mismatch(value, a) for a in args if a is not type(None)]
    if any(p is None for p in problems):
        return None
    return " or ".join(problems) + (" or null" if type(None) in args else "")


def _items(value, item) -> str | None:
    if not isinstance(value, (tuple, list)):
        return "a list"
    problem = next((p for p in (_mismatch(v, item) for v in value) if p is not None), None)
    return None if problem is None else f"a list, each {problem}"


def _mapping(value, key, item) -> str | None:
    if not isinstance(value, dict):
        return "a mapping"
    if all(_mismatch(k, key) is None and _mismatch(v, item) is None for k, v in value.items()):
        return None
    return f"a mapping of {_mismatch(_NOTHING, key)} to {_mismatch(_NOTHING, item)}"


def _scalar(value, hint) -> str | None:
    if hint is bool:
        return None if isinstance(value, bool) else "true or false"
    if hint is int:
        return None if isinstance(value, (int, np.integer)) and not isinstance(value, bool) else "a whole number"
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
            return "a number"
        return None if finite32(float(value)) else "a finite number (as float32)"
    if hint is str:
        return None if isinstance(value, str) else "a string"
    return None


def coerce(cls, name: str, value):
    """``value`` as the field ``name`` of the dataclass ``cls`` holds it: a whole number given for a float field
    is a float (``1`` from a command line or a YAML file means ``1.0``), a list given for a tuple a tuple."""
    hint = typing.get_type_hints(cls)[name]
    options = typing.get_args(hint) if typing.get_origin(hint) in (Union, types.UnionType) else (hint,)
    if isinstance(value, int) and not isinstance(value, bool) and float in options and int not in options:
        return float(value)
    if isinstance(value, list) and any(typing.get_origin(o) is tuple for o in options):
        return tuple(value)
    return value
