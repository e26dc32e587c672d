"""The configuration tree: frozen dataclasses whose fields carry their help text.

`TrainConfig` (uavjax.agents.config) holds an `EnvConfig` (uavjax.envs.config) in its `env`
field; both declare every field with `option(default, help)`. From that one tree come the
command lines (`uavjax.cli.add_config_arguments`), the JSON of a run (`to_dict` /
`from_dict`, which turns JSON lists back into the tuples the fields declare) and the
checks of a resume (`diff`).
"""

from __future__ import annotations

import dataclasses
import functools
import types
import typing
from typing import Any

from uavjax.errors import UsageError


def option(default: Any, help: str, choices: tuple | None = None,  # noqa: A002
           cli: bool = True, names: dict[str, Any] | None = None, train: bool = True,
           **kw) -> Any:
    """A dataclass field with its help text (and, for the command line, its choices; with
    `cli=False` a field that the scripts set themselves and train.py does not offer; with
    `train=False` a setting of an evaluation, which eval.py offers and train.py does not;
    with `names`, values the command line gives by name)."""
    meta = {"help": help, "cli": cli, "train": train} | (
        {"choices": choices} if choices is not None else {})
    if names is not None:
        meta["names"] = names
    if isinstance(default, (list, dict, set)) or dataclasses.is_dataclass(default):
        return dataclasses.field(default_factory=lambda: default, metadata=meta, **kw)
    return dataclasses.field(default=default, metadata=meta, **kw)


@functools.cache
def field_types(cls: type) -> dict[str, Any]:
    """Resolved type hints of a config dataclass (the modules use `from __future__`)."""
    return typing.get_type_hints(cls)


def base_type(hint: Any) -> tuple[Any, bool]:
    """(the type without `| None`, whether None is allowed)."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return rest[0], True
    return hint, False


def to_dict(config: Any) -> dict:
    """The tree as JSON-ready nested dicts."""
    return dataclasses.asdict(config)


def from_dict(cls: type, data: dict, where: str = "") -> Any:
    """Rebuild `cls` from `to_dict` output (after a JSON round trip); unknown keys and
    invalid values are a one-line ValueError."""
    if not isinstance(data, dict):
        raise UsageError(f"config{where} must be a mapping, got {type(data).__name__}")
    hints = field_types(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise UsageError(f"unknown option(s) in config{where}: {', '.join(unknown)}")
    kw = {}
    for name, value in data.items():
        hint, _ = base_type(hints[name])
        if dataclasses.is_dataclass(hint) and value is not None and not isinstance(value, hint):
            value = from_dict(hint, value, f"{where}.{name}")
        elif typing.get_origin(hint) is tuple and isinstance(value, (list, tuple)):
            item = typing.get_args(hint)[0]  # tuple[Stage, ...]: dataclasses from dicts
            value = tuple(from_dict(item, v, f"{where}.{name}[{i}]") if isinstance(v, dict)
                          and dataclasses.is_dataclass(item) else v
                          for i, v in enumerate(value))
        kw[name] = value
    return cls(**kw)


def diff(a: Any, b: Any, prefix: str = "") -> list[tuple[str, Any, Any]]:
    """(dotted name, a's value, b's value) for every leaf field that differs."""
    out = []
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if dataclasses.is_dataclass(x) and dataclasses.is_dataclass(y):
            out += diff(x, y, f"{prefix}{f.name}.")
        elif x != y:
            out.append((prefix + f.name, x, y))
    return out


def flag(name: str) -> str:
    """The command-line option of a (dotted) field name: "env.target_xy_range" ->
    "--target-xy-range" (uavjax.cli adds a nested config's fields without their prefix)."""
    return "--" + name.split(".")[-1].replace("_", "-")


def nest(flat: dict[str, Any]) -> dict[str, Any]:
    """{"algo": .., "env.scenario": ..} -> {"algo": .., "env": {"scenario": ..}}."""
    out: dict[str, Any] = {}
    for key, value in flat.items():
        outer, _, inner = key.partition(".")
        if inner:
            out.setdefault(outer, {})[inner] = value
        else:
            out[key] = value
    return out


def replace(config: Any, flat: dict[str, Any]) -> Any:
    """`config` with the (dotted) fields of `flat` replaced, one nested level deep."""
    fields = {}
    for name, value in nest(flat).items():
        nested = getattr(config, name)
        fields[name] = (dataclasses.replace(nested, **value) if isinstance(value, dict)
                        and dataclasses.is_dataclass(nested) else value)
    return dataclasses.replace(config, **fields)


def name_of(named: dict[str, Any], value: Any) -> str:
    """The name of `value` among `named` (an option's `names`), else "custom"."""
    return next((name for name, v in named.items() if v == value), "custom")
