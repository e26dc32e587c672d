"""The numbers of an env that its compiled programs take as inputs: the sensor faults'
magnitudes (uavjax.envs.faults) and the dynamics ranges (uavjax.envs.dynamics).

Which of them are on (away from their off value) fixes what a program computes; their
values do not. `structure(config)` is what fixes the programs, `values(config)` the arrays
that `UAVNavEnv.varied(values)` reads in their place inside one, so that eval.py compiles
one flight (uavjax.evaluation.Flight) for every value of a fault or a vehicle factor, e.g.
a robustness sweep's grid points of one factor. A field at its off value adds nothing to a
program: the nominal env is the nominal env bit for bit.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from uavjax.envs import dynamics
from uavjax.envs.config import EnvConfig

# EnvConfig's numeric faults (the others, dropout_reads and stuck_beam, shape the program)
FAULTS = ("lidar_noise_std", "lidar_bias", "beam_dropout", "target_noise_std",
          "velocity_noise_std")
FIELDS = FAULTS + dynamics.FIELDS


def _off(name: str):
    return dynamics.RANGES.get(name, 0.0)


def on(config: EnvConfig) -> frozenset[str]:
    """The fields of FIELDS that `config` sets away from their off value."""
    return set_on(values(config))


def set_on(values: dict) -> frozenset[str]:
    """The fields that `values` (those of `values()`) set away from their off value."""
    return frozenset(n for n, v in values.items() if not np.array_equal(v, _off(n)))


def structure(config: EnvConfig) -> tuple:
    """What fixes the env's compiled programs: every field of `config` but FIELDS, and
    which of FIELDS are on."""
    return tuple((f.name, getattr(config, f.name)) for f in dataclasses.fields(config)
                 if f.name not in FIELDS) + (("on", tuple(sorted(on(config)))),)


def values(config: EnvConfig) -> dict[str, np.ndarray]:
    """FIELDS of `config` as arrays of fixed shapes and dtypes (int32 for latency)."""
    return {n: np.asarray(getattr(config, n), np.int32 if n == "latency" else np.float32)
            for n in FIELDS}


def replace(config: EnvConfig, values: dict) -> EnvConfig:
    """`config` with `values` (those of `values()`, or tracers of them; training's schedule
    passes a stage's target_xy_range so) in place of its fields, unvalidated: what the env's
    traced code reads (EnvConfig checks Python numbers)."""
    out = copy.copy(config)
    for name, value in values.items():
        object.__setattr__(out, name, value)
    return out
