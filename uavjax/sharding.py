"""Training and evaluation over several devices with `jax.sharding` (docs/design.md).

A run's batch is split over a one-dimensional `Mesh` of the devices (axis "batch"); the
jitted code is unchanged and XLA's partitioner (GSPMD) places the work and the collectives:

- a group of seeds whose count the devices divide is split by seed: each device holds whole
  seeds (params, optimiser states, envs, replay buffer), no traffic but the auto-reset's
  any(done) and the policy delay's shared counter;
- otherwise the envs are split (`num_envs` a multiple of the device count): env states,
  LSTM carries and the replay buffer's env axis are sharded, params and optimiser states
  replicated; the minibatch gathered from the sharded buffer and the gradient's sums over it
  become cross-device reductions (XLA's all-reduce: the `pmean` of data-parallel SGD);
- evaluation rollouts split their episodes (when the devices divide their count).

The numbers equal the single-device run's up to float32 rounding: a sum split over devices
adds its parts in another order (tests/test_sharding.py measures it on two forced CPU
devices). One host only: a run's logs and checkpoints are written by one process.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from uavjax.errors import UsageError

AXIS = "batch"


def make_mesh(devices: int | None = None) -> Mesh | None:
    """A mesh over the first `devices` devices (default all); None for a single device, so
    that a one-device run compiles exactly as before. ValueError (one line) for a count the
    machine does not have."""
    available = jax.devices()
    n = len(available) if devices is None else int(devices)
    if not 1 <= n <= len(available):
        raise UsageError(f"--devices must be in 1..{len(available)} (the {jax.default_backend()}"
                         f" devices here), got {devices}")
    return None if n == 1 else Mesh(np.array(available[:n]), (AXIS,))


def split_axis(mesh: Mesh, seeds: int, num_envs: int) -> int:
    """0 to split by seed, 1 to split the envs; ValueError when neither divides."""
    n = mesh.size
    if seeds % n == 0:
        return 0
    if num_envs % n == 0:
        return 1
    raise UsageError(f"cannot split {seeds} seed(s) x {num_envs} envs over {n} devices: make "
                     f"--num-envs or the number of seeds a multiple of {n} (or --devices 1)")


def state_shardings(mesh: Mesh, ts: Any) -> Any:
    """The NamedShardings of a TrainingState stacked on the seed axis (uavjax.training)."""
    seeds, num_envs = ts.first.shape
    axis = split_axis(mesh, seeds, num_envs)
    by_seed = NamedSharding(mesh, P(AXIS))
    if axis == 0:
        return jax.tree.map(lambda _: by_seed, ts)
    per_env = NamedSharding(mesh, P(None, AXIS))
    replicated = NamedSharding(mesh, P())
    every = lambda tree, s: jax.tree.map(lambda _: s, tree)  # noqa: E731
    buffer = ts.buffer.replace(experience=every(ts.buffer.experience, per_env),
                               current_index=replicated, is_full=replicated)
    return ts.replace(params=every(ts.params, replicated), opt=every(ts.opt, replicated),
                      env_state=every(ts.env_state, per_env), carry=every(ts.carry, per_env),
                      first=per_env, buffer=buffer, rng=every(ts.rng, replicated),
                      env_steps=replicated, updates=replicated, ep_return=per_env)


def constrain_state(mesh: Mesh | None, ts: Any) -> Any:
    """`ts` pinned to its shardings inside jitted code (identity without a mesh)."""
    if mesh is None:
        return ts
    return jax.lax.with_sharding_constraint(ts, state_shardings(mesh, ts))


def place_state(mesh: Mesh | None, ts: Any) -> Any:
    """`ts` moved onto the mesh (after a restore; identity without a mesh)."""
    if mesh is None:
        return ts
    return jax.device_put(ts, state_shardings(mesh, ts))


def episode_constraint(mesh: Mesh | None, episodes: int) -> Callable[[Any], Any] | None:
    """For `evaluation.make_rollout`: pins a batch of `episodes` env states to a split of
    their leading axis; None without a mesh or when the devices do not divide `episodes`
    (the rollout then runs whole on every device)."""
    if mesh is None or episodes % mesh.size:
        return None
    spec = NamedSharding(mesh, P(AXIS))
    return lambda state: jax.lax.with_sharding_constraint(
        state, jax.tree.map(lambda _: spec, state))


def fetch(tree: Any) -> Any:
    """numpy copies of (possibly sharded) arrays."""
    return jax.device_get(tree)
