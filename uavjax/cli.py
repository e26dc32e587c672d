"""Shared command-line plumbing: one-line errors with exit code 2."""

from __future__ import annotations

import argparse
import math
import sys
from typing import NoReturn

from uavjax.agents.config import ALGOS, NETS  # noqa: F401  (re-exported for the scripts)

# Paper approach names -> (algorithm, network) (SPEC section 5).
APPROACHES = {
    "3DDC-D": ("td3", "lstm"),
    "3DDC-S": ("sac", "lstm"),
    "3DNDRL-D": ("ddpg", "mlp"),
    "3DNDRL-S": ("sac", "mlp"),
}


def enable_compilation_cache() -> None:
    """Persistent JAX compilation cache in $UAVJAX_JAX_CACHE, when set: a second run of a
    command skips most of its compile time. Off by default: jaxlib 0.9.2 logs a screen of
    harmless "Loading XLA:CPU AOT result" lines whenever it reads that cache."""
    import os

    path = os.environ.get("UAVJAX_JAX_CACHE")
    if path:
        import jax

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
non_negative_int = _int_at_least(0, "a non-negative integer")


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def add_env_arguments(parser: argparse.ArgumentParser, defaults: bool = True,
                      show_defaults: bool = True) -> None:
    """--scenario, --task, --no-wind, --seed; `defaults=False` leaves unset options None."""
    pick = lambda value: value if defaults else None  # noqa: E731
    say = lambda value: f" (default {value})" if show_defaults else ""  # noqa: E731
    parser.add_argument("--scenario", type=int, default=pick(2), choices=(1, 2),
                        help="1: empty arena; 2: four risers" + say(2))
    parser.add_argument("--task", default=pick("nav"), choices=("nav", "waypoint"),
                        help="nav: one target; waypoint: the scenario's list" + say("nav"))
    parser.add_argument("--no-wind", action="store_true", help="turn the OU wind off")
    parser.add_argument("--seed", type=int, default=pick(0), help="seed" + say(0))


def make_env(prog: str, args: argparse.Namespace, **overrides):
    """The env named by `add_env_arguments`' options (`overrides` win, scenario and task
    included); a bad value exits with one line."""
    import uavjax.envs as envs  # imported late: --help and bad input stay instant

    kw = dict(scenario=args.scenario, task=args.task, wind=not args.no_wind) | overrides
    try:
        return envs.make(**kw)
    except ValueError as err:
        fail(prog, str(err))
