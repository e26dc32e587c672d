"""Trajectory replay (flashbax) and the actor's unroll over replayed sequences.

The buffer keeps one (envs x time) trajectory per parallel env; a sample is B sequences of
burn-in + L consecutive steps. Every step stores the actor's carry *before* it saw `obs`
(R2D2's stored state) and `first`, true when `obs` starts an episode: the unroll starts
from the stored carry and zeroes it wherever a sequence crosses into a new episode, so a
sequence never carries memory from one episode into the next.
"""

from __future__ import annotations

import warnings
from typing import Callable

import flashbax as fbx
import jax
import jax.numpy as jnp
from flax import struct

from uavjax.agents.networks import Carry, reset_carry


@struct.dataclass
class Transition:
    obs: jnp.ndarray
    action: jnp.ndarray
    reward: jnp.ndarray
    terminal: jnp.ndarray
    """1 when the episode terminated at this step (arrival, collision): no bootstrap."""
    next_obs: jnp.ndarray
    """The true next observation, also at the last step of an episode (truncation bootstraps)."""
    first: jnp.ndarray
    """1 when `obs` is the first observation of an episode."""
    carry: Carry
    """The acting actor's carry before it saw `obs`."""


def make_buffer(num_envs: int, capacity: int, batch_size: int, sample_length: int):
    """flashbax trajectory buffer sampling `batch_size` sequences of `sample_length` steps;
    each env keeps its newest `capacity // num_envs` steps."""
    with warnings.catch_warnings():  # flashbax notes that max_size sets the time axis
        warnings.simplefilter("ignore", UserWarning)
        return fbx.make_trajectory_buffer(
            add_batch_size=num_envs, sample_batch_size=batch_size,
            sample_sequence_length=sample_length, period=1,
            min_length_time_axis=sample_length, max_size=capacity)


ApplyFn = Callable[[dict, jnp.ndarray, Carry], tuple[jnp.ndarray, Carry]]


def unroll(apply: ApplyFn, params, seq: Transition, burn_in: int, memoryless: bool,
           recurrent: bool) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Actor outputs at `obs` and at `next_obs` for the steps after the burn-in: (B, L, out).

    The output at `next_obs` uses the carry after `obs`: the same episode's history, also
    when `next_obs` is an episode's final observation.
    """
    if not recurrent:  # an MLP needs no time loop
        out, _ = apply(params, seq.obs[:, burn_in:], ())
        next_out, _ = apply(params, seq.next_obs[:, burn_in:], ())
        return out, next_out

    def cell(carry, x):
        obs, next_obs, first = x
        reset = jnp.ones_like(first, bool) if memoryless else first > 0
        carry = reset_carry(carry, reset)
        out, carry = apply(params, obs, carry)
        next_out, _ = apply(params, next_obs, carry)
        return carry, (out, next_out)

    time_major = lambda x: jnp.swapaxes(x, 0, 1)  # noqa: E731
    xs = (time_major(seq.obs), time_major(seq.next_obs), time_major(seq.first))
    carry = jax.tree.map(lambda c: c[:, 0], seq.carry)
    if burn_in:
        carry, _ = jax.lax.scan(cell, carry, jax.tree.map(lambda x: x[:burn_in], xs))
        carry = jax.lax.stop_gradient(carry)
    _, (out, next_out) = jax.lax.scan(cell, carry, jax.tree.map(lambda x: x[burn_in:], xs))
    return time_major(out), time_major(next_out)
