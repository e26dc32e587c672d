"""Command-line plumbing of the scripts: options generated from the config tree, one-line
errors with exit code 2, and usable output paths. The library never imports this module."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import typing
from typing import Any, NoReturn

from uavjax.configtree import base_type, field_types, flag, name_of
from uavjax.errors import UsageError


def enable_compilation_cache() -> None:
    """Persistent JAX compilation cache in $UAVJAX_JAX_CACHE, when set: a second run of a
    command skips most of its compile time. Off by default: jaxlib 0.9.2 logs a screen of
    harmless "Loading XLA:CPU AOT result" lines whenever it reads that cache. A process
    that set up its own cache (the tests', which keeps every program) keeps it."""
    path = os.environ.get("UAVJAX_JAX_CACHE")
    if path:
        import jax

        if jax.config.jax_compilation_cache_dir:
            return
        jax.config.update("jax_compilation_cache_dir", path)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)


def fail(prog: str, message: str) -> NoReturn:
    print(f"{prog}: error: {message}", file=sys.stderr)
    raise SystemExit(2)


class Parser(argparse.ArgumentParser):
    """argparse with a single-line error (no usage dump) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        fail(self.prog, message)


def _int_at_least(low: int, what: str):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected {what}, got {value}")
        return value

    return parse


positive_int = _int_at_least(1, "a positive integer")
integer = _int_at_least(-sys.maxsize, "an integer")


def seed_list(text: str) -> list[int]:
    """"0,1,2" -> [0, 1, 2]: distinct non-negative integers."""
    try:
        seeds = [int(t) for t in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seeds as 0,1,2, got {text!r}") from None
    if min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"expected distinct non-negative seeds, got {text!r}")
    return seeds


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


# Options generated from the config tree ------------------------------------------------
def add_config_arguments(parser: argparse.ArgumentParser, cls: type,
                         only: tuple[str, ...] | None = None, title: str | None = None,
                         defaults: dict[str, Any] | None = None,
                         presets: dict[str, dict[str, Any]] | None = None) -> list[str]:
    """One `--field-name` option per field of the config dataclass `cls`, with the field's
    help, type and choices; a nested config's fields become options of their own group
    (flat names: `--scenario`, not `--env.scenario`). Unset options parse to None. Returns
    the dotted names added ("algo", "env.scenario", ...); `only` names the fields to offer
    (default: those that train.py offers, every field but the evaluation settings, option's
    `train=False`); `defaults` overrides the default shown in the help; `presets` ({field:
    {preset: value}}) adds the presets' values."""
    group = parser.add_argument_group(title or f"{cls.__name__} options")
    hints = field_types(cls)
    added = []
    for f in dataclasses.fields(cls):
        offered = f.name in only if only is not None else f.metadata.get("train", True)
        if not (offered and f.metadata.get("cli", True)):
            continue
        hint, optional = base_type(hints[f.name])
        if dataclasses.is_dataclass(hint):
            nested = add_config_arguments(parser, hint, title=f"{hint.__name__} options "
                                          f"({f.name})", presets=presets)
            added += [f"{f.name}.{n}" for n in nested]
            continue
        default = (defaults or {}).get(f.name, f.default)
        help_text = f.metadata.get("help", "").replace("%", "%%")
        kw: dict[str, Any] = {"default": None, "dest": f.name}
        choices = f.metadata.get("choices")
        named = f.metadata.get("names")
        if named is not None:  # a value given by name (the schedule)
            shown = [f"default {name_of(named, default)}"] + [
                f"{name} {name_of(named, v)}"
                for name, v in (presets or {}).get(f.name, {}).items()]
            group.add_argument(flag(f.name), type=_named(named), metavar="{" + ",".join(named)
                               + "}", help=f"{help_text} ({'; '.join(shown)})", **kw)
            added.append(f.name)
            continue
        if hint is bool:  # --name / --no-name, one entry of the help
            kw["action"] = argparse.BooleanOptionalAction
        elif typing.get_origin(hint) is tuple:
            whole = typing.get_args(hint)[0] is int
            kw.update(type=integer if whole else finite_float, nargs=len(typing.get_args(hint)),
                      metavar="N" if whole else "X")
        elif choices is not None:
            kw.update(choices=choices, type=_choice(choices))
        else:
            kw["type"] = {int: integer, float: finite_float}.get(hint, str)
            if optional and hint in (int, float):  # "none" sets it to None
                kw["type"] = _or_none(kw["type"])
        if default is not None:
            shown = [f"default {_shown(default)}"] + [
                f"{name} {_shown(v)}" for name, v in (presets or {}).get(f.name, {}).items()]
            help_text += f" ({'; '.join(shown)})"
        group.add_argument(flag(f.name), help=help_text, **kw)
        added.append(f.name)
    return added


# What an optional number's option parses "none" to (given_options makes it None).
_NONE = object()


def _or_none(parse):
    """`parse`, or _NONE for "none"."""
    def parse_or_none(text: str):
        return _NONE if text.lower() == "none" else parse(text)

    parse_or_none.__name__ = parse.__name__  # argparse names the type in its errors
    return parse_or_none


def _named(named: dict[str, Any]):
    """Text -> the value it names (an unknown name: argparse's one-line error)."""
    def parse(text: str):
        if text not in named:
            raise argparse.ArgumentTypeError(f"invalid choice: {text!r} (choose from "
                                             f"{', '.join(named)})")
        return named[text]

    return parse


def _choice(choices: tuple):
    """Text -> the choice it names (choices may mix types: scenario 1, 2 or "random")."""
    def parse(text: str):
        for c in choices:
            if str(c) == text:
                return c
        return text  # argparse then reports the invalid choice

    return parse


def _shown(value: Any) -> str:
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, tuple):
        return " ".join(map(str, value))
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10_000:
        return f"{value:,}"
    return str(value)


def given_options(args: argparse.Namespace, names: list[str]) -> dict[str, Any]:
    """{dotted name: value} of the generated options set on the command line."""
    out = {}
    for name in names:
        value = getattr(args, name.split(".")[-1], None)
        if value is _NONE:
            out[name] = None
        elif value is not None:
            out[name] = tuple(value) if isinstance(value, list) else value
    return out


def run(prog: str, fn, *args, **kw) -> Any:
    """What `fn(*args, **kw)` returns; a UsageError (bad input: uavjax.errors) printed as one
    line, with exit code 2."""
    try:
        return fn(*args, **kw)
    except UsageError as err:
        fail(prog, str(err))
