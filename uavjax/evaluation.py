"""Deterministic batched rollouts: every episode of a fixed seeded set side by side.

`make_rollout(env, policy, init_carry, num_episodes)` returns a jittable
`rollout(params, key) -> EpisodeStats`, one program of the env and the policy (training's
evaluations, the stacked seeds of an accelerator); `Flight(env, num_episodes)` steps the same
episodes from Python with the env's programs compiled once for every policy flown in it
(eval.py on a CPU). Episodes run side by side (vmap) until all have ended or the time limit;
an episode's numbers stop counting at its end. The same key gives the same targets and wind
to every policy (a paired comparison): the wind's random stream lives in the env state and
does not depend on the actions. `record=True` also keeps every episode's path (for the
trajectory figures).
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
from flax import struct

from uavjax.envs import variation
from uavjax.envs.navigation import UAVNavEnv

# rollout_policy(params, state (batched env State), carry) -> (action (n, 3), carry);
# init_carry((n,)) -> carry. A learned policy reads `state.obs` (`on_obs`); BUG2 reads more.
# (Not to be confused with uavjax.policy.Policy, a loaded checkpoint's actor.)
RolloutPolicy = Callable[[Any, Any, Any], tuple[jnp.ndarray, Any]]


def on_obs(policy: Callable[[Any, jnp.ndarray, Any], tuple[jnp.ndarray, Any]]
           ) -> RolloutPolicy:
    """A policy of the observation, `policy(params, obs, carry)`, as a rollout policy."""
    return lambda params, state, carry: policy(params, state.obs, carry)


@struct.dataclass
class EpisodeStats:
    """Per episode, shape (num_episodes,)."""

    success: jnp.ndarray
    collision: jnp.ndarray
    timeout: jnp.ndarray
    steps: jnp.ndarray
    """Control steps until the end (the time limit for a time-out)."""
    ret: jnp.ndarray
    waypoints: jnp.ndarray
    """Targets reached."""
    distance: jnp.ndarray
    """Start-to-(first-)target distance."""
    nonfinite: jnp.ndarray
    target: jnp.ndarray
    """(num_episodes, 3): the (first) target."""
    path: jnp.ndarray | None = None
    """With `record=True`: (max_steps + 1, num_episodes, 3) positions, NaN after the end."""
    layout: Any = None
    """In a random world: each episode's obstacles (uavjax.envs.worlds.Layout, batched)."""


def summarise(stats: EpisodeStats, ctrl_dt: float, num_targets: int) -> dict[str, float]:
    """Success/collision/time-out rates, mean return, times in s (over all episodes, and
    over the successful ones), waypoint percentage, mean start-to-target distance."""
    s = jax.device_get(stats)
    success = s.success > 0
    time = s.steps * ctrl_dt
    return {
        "success": float(success.mean()),
        "collision": float((s.collision > 0).mean()),
        "timeout": float((s.timeout > 0).mean()),
        "return": float(s.ret.mean()),
        "time_all": float(time.mean()),
        "time_success": float(time[success].mean()) if success.any() else float("nan"),
        "waypoint_pct": float(100.0 * (s.waypoints / num_targets).mean()),
        "target_distance": float(s.distance.mean()),
        "nonfinite": float((s.nonfinite > 0).sum()),
    }


def _programs(env: UAVNavEnv, num_episodes: int, limit: int, record: bool,
              constrain: Callable[[Any], Any] | None):
    """`begin(key) -> (state, done, stats)` and `advance(t, state, action, done, stats) ->
    (state, done, stats, all_done)`: the env's part of a rollout, around the policy's."""
    pin = constrain or (lambda state: state)
    reset, step = jax.vmap(env.reset), jax.vmap(env.step)
    position = jax.vmap(env.position)

    def begin(key: jax.Array):
        state = pin(reset(jax.random.split(key, num_episodes)))
        zeros = jnp.zeros((num_episodes,))
        stats = EpisodeStats(success=zeros, collision=zeros, timeout=zeros,
                             steps=jnp.zeros((num_episodes,), jnp.int32), ret=zeros,
                             waypoints=zeros, distance=state.metrics["distance"],
                             nonfinite=zeros, target=state.info["target"],
                             layout=state.info.get("layout"))
        if record:
            path = jnp.full((limit + 1, num_episodes, 3), jnp.nan)
            stats = stats.replace(path=path.at[0].set(position(state.pipeline_state)))
        return state, jnp.zeros((num_episodes,), bool), stats

    def advance(t, state, action, done, stats):
        state = pin(step(state, action))
        live = ~done
        m = state.metrics
        f = lambda x: jnp.where(live, x, 0.0)  # noqa: E731
        stats = stats.replace(
            success=stats.success + f(m["success"]),
            collision=stats.collision + f(m["collision"]),
            ret=stats.ret + f(state.reward),
            waypoints=stats.waypoints + f(m["arrivals"]),
            nonfinite=stats.nonfinite + f(m["nonfinite"]),
            steps=stats.steps + live.astype(jnp.int32))
        if record:
            pos = jnp.where(live[:, None], position(state.pipeline_state), jnp.nan)
            stats = stats.replace(path=stats.path.at[t + 1].set(pos))
        done = done | (state.done > 0)
        return state, done, stats, jnp.all(done)

    return begin, advance


def _finish(done, stats: EpisodeStats) -> EpisodeStats:
    return stats.replace(timeout=(~done).astype(jnp.float32))


def make_rollout(env: UAVNavEnv, policy: RolloutPolicy,
                 init_carry: Callable[[tuple[int, ...]], Any],
                 num_episodes: int, max_steps: int | None = None, record: bool = False,
                 constrain: Callable[[Any], Any] | None = None):
    """A jittable `rollout(params, key) -> EpisodeStats` over `num_episodes` episodes;
    `constrain` (uavjax.sharding.episode_constraint) pins the env states' sharding."""
    limit = env.episode_length if max_steps is None else max_steps
    begin, advance = _programs(env, num_episodes, limit, record, constrain)

    def rollout(params, key: jax.Array) -> EpisodeStats:
        state, done, stats = begin(key)

        def cond(c):
            t, _, _, done, _ = c
            return (t < limit) & ~jnp.all(done)

        def body(c):
            t, state, carry, done, stats = c
            action, carry = policy(params, state, carry)
            state, done, stats, _ = advance(t, state, action, done, stats)
            return t + 1, state, carry, done, stats

        _, _, _, done, stats = jax.lax.while_loop(
            cond, body, (jnp.int32(0), state, init_carry((num_episodes,)), done, stats))
        return _finish(done, stats)

    return rollout


class Flight:
    """`make_rollout`'s episodes stepped from Python: the env's programs (the reset and a
    control step with the episodes' bookkeeping) compiled once for an env's structure
    (uavjax.envs.variation: its sensor faults' and dynamics ranges' values are inputs) and
    an episode count, the policy's apart, so that every policy flown in one env, and in
    every env of that structure, shares the env's compiled code (the env is nearly all of
    a rollout's compile time). `fly(policy, init_carry, params, key, values)` flies the
    episodes of `make_rollout`'s program, with its bookkeeping, in the env of `values`
    (default the env's own), and stops stepping once every episode has ended; its numbers
    are that program's but for the last bits that XLA rounds otherwise where it fuses the
    policy with the env's step."""

    def __init__(self, env: UAVNavEnv, num_episodes: int, max_steps: int | None = None,
                 record: bool = False, constrain: Callable[[Any], Any] | None = None):
        self.env, self.num_episodes = env, num_episodes
        self.limit = env.episode_length if max_steps is None else max_steps
        self.values = variation.values(env.config)
        self.on = variation.on(env.config)

        def programs(values):
            return _programs(env.varied(values), num_episodes, self.limit, record, constrain)

        def begin(values, key):
            return programs(values)[0](key)

        def advance(values, t, state, action, done, stats):
            return programs(values)[1](t, state, action, done, stats)

        self.begin, self.advance = jax.jit(begin), jax.jit(advance, donate_argnums=5)

    def warm(self, key: jax.Array):
        """Compile both programs (one reset and one step with zero actions); returns the
        reset's state (to compile a policy on)."""
        state, done, stats = self.begin(self.values, key)
        jax.block_until_ready(self.advance(self.values, jnp.int32(0), state,
                                           jnp.zeros((self.num_episodes, 3)), done, stats))
        return state

    def fly(self, policy: RolloutPolicy, init_carry: Callable[[tuple[int, ...]], Any],
            params, key: jax.Array, values: dict | None = None,
            observe: Callable[[Any, jax.Array], None] | None = None) -> EpisodeStats:
        """`policy` jitted (it runs once per control step); `values`: those of an env of
        this flight's structure (uavjax.envs.variation.values); `observe(state, done)`, if
        given, is called with the episodes' states after the reset and after every control
        step, `done` marking the episodes ended by then (what uavjax.video records)."""
        if values is not None and variation.set_on(values) != self.on:
            raise ValueError(f"a flight of an env with {sorted(self.on)} on cannot fly one "
                             f"with {sorted(variation.set_on(values))} on")
        values = jax.device_put(self.values if values is None else values)
        state, done, stats = self.begin(values, key)
        if observe is not None:
            observe(state, done)
        carry = init_carry((self.num_episodes,))
        for t in range(self.limit):
            action, carry = policy(params, state, carry)
            state, done, stats, all_done = self.advance(values, jnp.int32(t), state, action,
                                                         done, stats)
            if observe is not None:
                observe(state, done)
            if all_done:
                break
        return _finish(done, stats)
