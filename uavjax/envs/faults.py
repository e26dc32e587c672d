"""Sensor faults: what the agent's observation and the flight controller's velocity
estimate get wrong about the world (EnvConfig's "sensor faults" fields, all off by default).

The env computes its physics, collisions, arrivals and rewards from the true lidar ranges and
the true target; only the observation passes through `sense`, which in order adds the range
bias and Gaussian range noise (clipped to [0, max_range]), drops beams (each beam, each
control step, with probability `beam_dropout`, reading max range or zero), freezes the stuck
beam at what it read at the episode's start, and adds Gaussian noise to the target's
position relative to the vehicle (per axis, m) before its heading, elevation and distance
are computed. The velocity estimate that the flight controller feeds back at every physics
step gets Gaussian noise of velocity_noise_std per axis (UAVNavEnv.physics). The faults draw
from a stream of their own, so that a seed's wind and targets are the nominal env's; with
every fault off the env is the nominal env bit for bit.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavjax.envs import dynamics, variation
from uavjax.envs.config import EnvConfig

FIELDS = ("lidar_noise_std", "lidar_bias", "beam_dropout", "dropout_reads", "stuck_beam",
          "target_noise_std", "velocity_noise_std")  # EnvConfig's
STREAM = 0x5EED_FA17  # the faults' own random stream, folded out of the env's


def key(rng: jax.Array) -> jax.Array:
    """The faults' key of a reset or step: folded out of the env's key, which goes on as
    without faults, so that the wind and the targets of a seed are the nominal env's."""
    return jax.random.fold_in(rng, STREAM)


def active(config: EnvConfig) -> bool:
    """Whether any fault of the observation is on (velocity_noise_std acts in the
    physics)."""
    observed = set(variation.FAULTS) - {"velocity_noise_std"}
    return config.stuck_beam is not None or not variation.on(config).isdisjoint(observed)


def label(fields: dict) -> str:
    """The sensor faults and dynamics ranges (uavjax.envs.dynamics) set in `fields`
    (EnvConfig fields) as a file-name suffix, e.g. "-beam_dropout0.1-stuck_beam3" or
    "-mass_scale1.3-latency0-4"; empty where none is set."""
    def shown(k, v):
        if isinstance(v, str):
            return f"-{k}-{v}"
        if isinstance(v, (tuple, list)):
            return f"-{k}{v[0]:g}" + (f"-{v[1]:g}" if v[1] != v[0] else "")
        return f"-{k}{v:g}"

    set_ = {k: fields[k] for k in FIELDS + dynamics.FIELDS
            if fields.get(k) not in (None, 0, 0.0)
            and not (k == "dropout_reads" and fields[k] == "max")
            and not (k in dynamics.RANGES and tuple(fields[k]) == dynamics.RANGES[k])}
    return "".join(shown(k, v) for k, v in set_.items())


def sense(key: jax.Array, ranges: jnp.ndarray, rel_target: jnp.ndarray, stuck: jnp.ndarray,
          config: EnvConfig, stuck_index: int | None = None,
          on: frozenset[str] | None = None) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(the ranges, the relative target position) as the faulty sensors report them;
    `stuck` is the stuck beam's frozen reading (ignored without a stuck beam), at
    `stuck_index` of `ranges` (default the observation's `stuck_beam`; BUG2's 1080-beam
    scan passes the same direction's index). `on`: the faults that are on (default
    `variation.on(config)`; given where `config`'s values are traced)."""
    on = variation.on(config) if on is None else on
    k_noise, k_drop, k_target = jax.random.split(key, 3)
    out = ranges
    if "lidar_bias" in on or "lidar_noise_std" in on:
        out = out + config.lidar_bias
        if "lidar_noise_std" in on:
            out = out + config.lidar_noise_std * jax.random.normal(k_noise, out.shape)
        out = jnp.clip(out, 0.0, config.max_range)
    if "beam_dropout" in on:
        dropped = jax.random.uniform(k_drop, out.shape) < config.beam_dropout
        value = config.max_range if config.dropout_reads == "max" else 0.0
        out = jnp.where(dropped, value, out)
    if config.stuck_beam is not None:
        out = out.at[config.stuck_beam if stuck_index is None else stuck_index].set(stuck)
    if "target_noise_std" in on:
        rel_target = rel_target + config.target_noise_std * jax.random.normal(k_target, (3,))
    return out.astype(ranges.dtype), rel_target
