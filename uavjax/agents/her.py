"""Hindsight experience replay (HER; Andrychowicz et al., 2017) for replayed sequences.

The task's reward is sparse (+arrival at the target, -collision) and depends on the target
only through arrival, and an observation depends on it only through its last three entries
(heading, elevation, distance: uavjax.envs.observation.TARGET), which follow from the
vehicle's pose. So a replayed sequence can be relabelled with another target: a position
the drone reached later in the same episode (HER's "future" strategy). Relabelled, its
steps arrive where the drone came within `arrival_radius` of that position, and a sequence
of failures becomes one of success.

`sample` draws sequences as flashbax's trajectory buffer does (uniform over valid starts,
the oldest data at the write head when full), each `horizon` steps longer, and relabels a
fraction `ratio` of them: the target becomes the position after a step drawn uniformly from
the window's last step to `horizon` steps later, as long as the episode of the window's last
step lasts. Only that episode's steps in the window are relabelled: their observations'
target entries, reward, termination and, after a new arrival inside the window, the next
step's `first` (the relabelled episode ends there). Collisions and non-finite steps keep
their reward and termination. The learner sees a normal window of `window` steps.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from uavjax.agents.replay import Transition
from uavjax.envs.config import EnvConfig
from uavjax.envs.navigation import target_features


def sample(state, key: jax.Array, batch_size: int, window: int, horizon: int, ratio: float,
           env: EnvConfig) -> Transition:
    """`batch_size` sequences of `window` steps from a flashbax trajectory buffer state
    whose transitions carry `pose`, a fraction `ratio` of them relabelled (module doc)."""
    exp = state.experience
    rows, length = exp.reward.shape[:2]
    total = window + horizon
    k_start, k_row, k_goal, k_which = jax.random.split(key, 4)
    # flashbax's trajectory_buffer.sample with period 1, for sequences of `total` steps.
    max_time = jnp.where(state.is_full, length, state.current_index)
    head = jnp.where(state.is_full, state.current_index, 0)
    start = (head + jax.random.randint(k_start, (batch_size,), 0,
                                       jnp.maximum(max_time - total + 1, 1))) % length
    row = jax.random.randint(k_row, (batch_size,), 0, rows)[:, None]
    time = (start[:, None] + jnp.arange(total)) % length
    seq = jax.tree.map(lambda x: x[row, time[:, :window]], exp)
    later = time[:, window:]
    return relabel(seq, exp.first[row, later], exp.pose[row, later], k_goal, k_which, ratio,
                   env)


def relabel(seq: Transition, later_first: jnp.ndarray, later_pose: jnp.ndarray,
            k_goal: jax.Array, k_which: jax.Array, ratio: float, env: EnvConfig) -> Transition:
    """Relabel `seq` ((B, W) steps) with targets reached after its last step or within the
    `horizon` steps after it (`later_first` (B, H), `later_pose` (B, H, 8))."""
    batch, window = seq.reward.shape
    # The steps after the window that continue the episode of its last step.
    goes_on = jnp.cumsum(later_first, axis=1) == 0  # (B, H)
    candidates = 1 + jnp.sum(goes_on, axis=1)  # the window's last step, then those
    pick = jnp.floor(jax.random.uniform(k_goal, (batch,)) * candidates).astype(jnp.int32)
    reached = jnp.concatenate([seq.pose[:, -1:, 4:7], later_pose[..., 4:7]], axis=1)
    goal = jnp.take_along_axis(reached, pick[:, None, None], axis=1)  # (B, 1, 3)
    chosen = ((jax.random.uniform(k_which, (batch,)) < ratio)
              & jnp.all(jnp.isfinite(goal[:, 0]), axis=-1))
    # Steps of the window in the episode of its last step: no episode starts after them.
    starts_after = jnp.flip(jnp.cumsum(jnp.flip(seq.first, 1), axis=1), 1) - seq.first
    mask = chosen[:, None] & (starts_after == 0)  # (B, W)

    hard = (seq.terminal > 0) & (seq.reward != env.arrival_reward)  # collision, non-finite
    next_pos = seq.pose[..., 4:7]
    arrived = (jnp.linalg.norm(goal - next_pos, axis=-1) < env.arrival_radius) & ~hard
    reward = jnp.where(hard, seq.reward, jnp.where(arrived, env.arrival_reward, 0.0))
    terminal = (hard | arrived).astype(seq.terminal.dtype)
    obs = seq.obs.at[..., -3:].set(target_features(goal - seq.pose[..., :3], seq.pose[..., 3]))
    next_obs = seq.next_obs.at[..., -3:].set(
        target_features(goal - next_pos, seq.pose[..., 7]))
    keep_next = (mask & ~hard)[..., None]  # a hard end's next_obs may be non-finite: unused
    ends = mask & arrived  # a relabelled arrival ends the relabelled episode: a new one starts
    first = seq.first.at[:, 1:].set(jnp.maximum(seq.first[:, 1:], ends[:, :-1]))
    return seq.replace(
        obs=jnp.where(mask[..., None], obs, seq.obs),
        next_obs=jnp.where(keep_next, next_obs, seq.next_obs),
        reward=jnp.where(mask, reward, seq.reward),
        terminal=jnp.where(mask, terminal, seq.terminal),
        first=first.astype(seq.first.dtype))
