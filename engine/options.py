"""A config dataclass's fields as command-line flags and as API fields, so that each default, range and
description is written once, in the dataclass: the field's default, its `Annotated[..., Interval(...)]`
range or its `Literal[...]` choices, and the docstring under it (as CleanRL derives its command line from
its `Args` dataclass).
"""

from __future__ import annotations

import argparse
import ast
import inspect
import itertools
import math
import textwrap
import types
import typing
from collections.abc import Callable, Iterable
from dataclasses import MISSING, dataclass, fields
from functools import cache
from typing import Any

import annotated_types
from pydantic import Field

SEED_MAX = 2**31 - 1
"""The largest seed a config or a job takes (a signed 32-bit integer, which every RNG here accepts)."""


@dataclass(frozen=True)
class Option:
    """One field of a config dataclass."""

    name: str
    type: type  # int, float, bool, or str (with choices)
    default: Any
    doc: str
    nullable: bool = False
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple[str, ...] = ()
    """The values of a `Literal[...]` field of strings."""

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")

    @property
    def allowed(self) -> str:
        """The range as text: "[1, 1000000]", "(0, inf)"; "" when there is none (choices are not a range)."""
        if self.ge is None and self.gt is None and self.le is None and self.lt is None:
            return ""
        lo = f"[{self.ge}" if self.ge is not None else (f"({self.gt}" if self.gt is not None else "(-inf")
        hi = f"{self.le}]" if self.le is not None else (f"{self.lt})" if self.lt is not None else "inf)")
        return f"{lo}, {hi}"

    def admits(self, value: float) -> bool:
        return (
            math.isfinite(value)
            and (self.ge is None or value >= self.ge)
            and (self.gt is None or value > self.gt)
            and (self.le is None or value <= self.le)
            and (self.lt is None or value < self.lt)
        )


@cache
def options(config: type, only: tuple[str, ...] | None = None) -> dict[str, Option]:
    """The fields of a frozen dataclass whose fields are numbers (int or float, optionally None), bools or
    string choices (Literal), in order; with `only`, just those fields (the others may be of any type)."""
    hints = typing.get_type_hints(config, include_extras=True)
    docs = field_docstrings(config)
    out = {}
    for f in fields(config):
        if only is not None and f.name not in only:
            continue
        hint, bounds = hints[f.name], {}
        if typing.get_origin(hint) is typing.Annotated:
            hint, *metadata = typing.get_args(hint)
            for item in metadata:
                for bound in item if isinstance(item, annotated_types.GroupedMetadata) else [item]:
                    for key in ("ge", "gt", "le", "lt"):
                        if hasattr(bound, key):
                            bounds[key] = getattr(bound, key)
        nullable = isinstance(hint, types.UnionType) and type(None) in typing.get_args(hint)
        if nullable:
            (hint,) = (a for a in typing.get_args(hint) if a is not type(None))
        choices = _string_choices(hint)
        if not (choices or hint in (int, float, bool)) or f.default is MISSING:
            raise TypeError(
                f"{config.__name__}.{f.name}: an option is an int, float, bool or Literal-of-strings field with a "
                "default"
            )
        kind = str if choices else hint
        out[f.name] = Option(f.name, kind, f.default, docs.get(f.name, ""), nullable, choices=choices, **bounds)
    return out


def _string_choices(hint: Any) -> tuple[str, ...]:
    """The values of a Literal of strings; () for any other type."""
    if typing.get_origin(hint) is not typing.Literal:
        return ()
    values = typing.get_args(hint)
    return values if all(isinstance(v, str) for v in values) else ()


def field_docstrings(config: type) -> dict[str, str]:
    """The string literal under each annotated field of a class (Python keeps none of them at run time)."""
    body = ast.parse(textwrap.dedent(inspect.getsource(config))).body[0].body
    docs = {}
    for field, after in itertools.pairwise(body):
        if (
            isinstance(field, ast.AnnAssign)
            and isinstance(field.target, ast.Name)
            and isinstance(after, ast.Expr)
            and isinstance(after.value, ast.Constant)
            and isinstance(after.value.value, str)
        ):
            docs[field.target.id] = " ".join(after.value.value.split())
    return docs


def parse_number(option: Option, name: str | None = None) -> Callable[[str], float | int | str | None]:
    """An argparse type: the text as the option's type, or an error that names the flag and its range."""
    name = name or option.flag
    if option.type is bool:
        return lambda text: _parse_bool(text, name)
    if option.choices:
        return lambda text: _parse_choice(text, name, option.choices)
    kind = "an integer" if option.type is int else "a finite number"
    expected = f"{kind} in {option.allowed}" if option.allowed else kind

    def parse(text: str):
        if option.nullable and text.lower() == "none":
            return None
        try:
            value = option.type(text)
        except ValueError:
            value = None
        if value is None or not option.admits(value):
            raise argparse.ArgumentTypeError(f"{name} must be {expected}, got {text}")
        return value

    return parse


def _parse_bool(text: str, name: str) -> bool:
    words = {"true": True, "yes": True, "1": True, "false": False, "no": False, "0": False}
    if text.lower() not in words:
        raise argparse.ArgumentTypeError(f"{name} must be true or false, got {text}")
    return words[text.lower()]


def _parse_choice(text: str, name: str, choices: tuple[str, ...]) -> str:
    if text not in choices:
        raise argparse.ArgumentTypeError(f"{name} must be {' or '.join(choices)}, got {text}")
    return text


def int_range(lo: int, hi: int, name: str) -> Callable[[str], int]:
    """An argparse type for an integer in [lo, hi]; `name` is the flag ("--workers") its errors name."""
    return parse_number(Option(_field_name(name), int, None, "", ge=lo, le=hi))


def float_range(lo: float, hi: float, name: str) -> Callable[[str], float]:
    """An argparse type for a finite number in [lo, hi]; `name` is the flag ("--seconds") its errors name."""
    return parse_number(Option(_field_name(name), float, None, "", ge=lo, le=hi))


def _field_name(flag: str) -> str:
    """The field name of a flag, "ray_workers" for "--ray-workers", so that `Option.flag` gives the flag back."""
    return flag.removeprefix("--").replace("-", "_")


def add_flags(
    parser: argparse.ArgumentParser, config: type, required: Iterable[str] = (), only: Iterable[str] | None = None
) -> None:
    """One flag per field (`--envs-per-worker` for envs_per_worker): its docstring as help, range checked;
    a field named in `required` has no default on the command line."""
    required = set(required)
    for option in options(config, None if only is None else tuple(only)).values():
        must = option.name in required
        shown = "required" if must else f"default {option.default}"
        if option.choices:
            shown = f"One of {', '.join(option.choices)}; {shown}."
        else:
            shown = f"In {option.allowed}; {shown}." if option.allowed else f"{shown.capitalize()}."
        parser.add_argument(
            option.flag,
            dest=option.name,
            type=parse_number(option),
            required=must,
            default=None if must else option.default,
            metavar="{" + ",".join(option.choices) + "}" if option.choices else option.type.__name__.upper(),
            help=f"{option.doc} {shown}".replace("%", "%%"),
        )


def from_flags(config: type, args: argparse.Namespace, only: Iterable[str] | None = None, **overrides: Any) -> Any:
    """The config the parsed flags of `add_flags` describe (fields outside `only` keep their defaults)."""
    names = options(config, None if only is None else tuple(only))
    return config(**{name: getattr(args, name) for name in names} | overrides)


def api_fields(config: type, names: Iterable[str]) -> dict[str, Any]:
    """Pydantic field definitions (for `pydantic.create_model`) of the named fields: default, range and
    description from the dataclass."""
    out = {}
    for name in names:
        option = options(config)[name]
        annotation = typing.Literal[option.choices] if option.choices else option.type
        annotation = annotation | None if option.nullable else annotation
        bounds = {key: getattr(option, key) for key in ("ge", "gt", "le") if getattr(option, key) is not None}
        if option.type is float:
            bounds["allow_inf_nan"] = False
        description = f"{option.doc} In {option.allowed}." if option.allowed else option.doc
        out[name] = (annotation, Field(option.default, description=description, **bounds))
    return out
