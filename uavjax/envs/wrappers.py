"""Vectorisation, time limit and auto-reset, stacked as brax does (Vmap -> Episode -> AutoReset).

brax's own AutoResetWrapper restores a cached first state, so every episode of an env would
fly to the same target in the same wind. `AutoResetWrapper` here resets finished envs for
real: a new target, a new wind draw and (optionally) a new start, from each env's own rng.
"""

from __future__ import annotations

from typing import Any, Callable

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State, Wrapper
from brax.envs.wrappers.training import EpisodeWrapper, VmapWrapper

# info entries owned by the wrappers; every other entry belongs to the env and is reset.
_WRAPPER_KEYS = ("steps", "truncation", "episode_metrics", "episode_done", "final_obs")


class AutoResetWrapper(Wrapper):
    """Replaces finished envs by a fresh `reset`; `info['final_obs']` keeps the last
    observation of the finished episode (for bootstrapping truncated transitions)."""

    def _keep_final(self, state: State) -> State:
        state.info["final_obs"] = state.obs
        return state

    def reset(self, rng: jax.Array) -> State:
        return self._keep_final(self.env.reset(rng))

    def step(self, state: State, action: jax.Array) -> State:
        if "steps" in state.info:
            steps = jnp.where(state.done, jnp.zeros_like(state.info["steps"]),
                              state.info["steps"])
            state.info.update(steps=steps)
        state = state.replace(done=jnp.zeros_like(state.done))
        state = self._keep_final(self.env.step(state, action))
        return jax.lax.cond(jnp.any(state.done), self._reset_done, lambda s: s, state)

    def _reset_done(self, state: State) -> State:
        done = state.done
        keys = jax.vmap(jax.random.fold_in, in_axes=(0, None))(state.info["rng"], 1)
        fresh = self.env.reset(keys)

        def pick(new, old):
            mask = jnp.reshape(done, done.shape + (1,) * (old.ndim - done.ndim))
            return jnp.where(mask > 0, new, old)

        info = dict(state.info)
        for key, value in fresh.info.items():
            if key not in _WRAPPER_KEYS:
                info[key] = jax.tree.map(pick, value, state.info[key])
        return state.replace(
            pipeline_state=jax.tree.map(pick, fresh.pipeline_state, state.pipeline_state),
            obs=pick(fresh.obs, state.obs),
            info=info,
        )


class RandomizedVmapWrapper(Wrapper):
    """brax's DomainRandomizationVmapWrapper for uavjax: `randomization_fn(mjx_model)`
    returns a batched model and its in_axes (brax's contract), drawn once when wrapped;
    env i resets and steps with model i. The flight controller keeps the nominal model's
    constants; uavjax's own ranges (uavjax.envs.dynamics) draw per reset instead."""

    def __init__(self, env: Env, randomization_fn: Callable):
        super().__init__(env)
        self._models, self._in_axes = randomization_fn(env.unwrapped.mjx_model)

    def _with(self, fn: Callable, model, *args):
        base = self.env.unwrapped
        nominal = base._mjx_model
        base._mjx_model = model
        try:
            return fn(*args)
        finally:
            base._mjx_model = nominal

    def reset(self, rng: jax.Array) -> State:
        return jax.vmap(lambda m, k: self._with(self.env.reset, m, k),
                        in_axes=(self._in_axes, 0))(self._models, rng)

    def step(self, state: State, action: jax.Array) -> State:
        return jax.vmap(lambda m, s, a: self._with(self.env.step, m, s, a),
                        in_axes=(self._in_axes, 0, 0))(self._models, state, action)


def wrap_for_training(
    env: Env,
    episode_length: int | None = None,
    action_repeat: int = 1,
    randomization_fn: Callable | None = None,
) -> Wrapper:
    """Batched env with a time limit (truncation, not termination) and full auto-reset.

    `reset` takes a batch of keys (num_envs, 2). The signature matches brax's
    `envs.training.wrap`, so it can be passed as `wrap_env_fn` to brax's training agents.
    `episode_length` defaults to the task's time limit; `randomization_fn` (brax's: a
    batched model and its in_axes from the model) gives each env a model of its own
    (`RandomizedVmapWrapper`).
    """
    if episode_length is None:
        episode_length = env.episode_length
    if episode_length <= 0:
        raise ValueError(f"episode_length must be positive, got {episode_length}")
    env = (VmapWrapper(env) if randomization_fn is None
           else RandomizedVmapWrapper(env, randomization_fn))
    env = EpisodeWrapper(env, episode_length, action_repeat)
    return AutoResetWrapper(env)


def random_rollout(env: Env, num_envs: int, steps: int,
                   record: Callable[[State], Any]) -> Callable:
    """`rollout(state, key) -> (state, records)`: `steps` steps of the batched `env` (as
    `wrap_for_training` gives) under uniform random actions in [-1, 1], `record(state)`
    stacked after every step. Jittable; the env benchmark and the soak fly it."""
    def rollout(state: State, key: jax.Array):
        def body(s, k):
            s = env.step(s, jax.random.uniform(k, (num_envs, env.action_size), minval=-1,
                                               maxval=1))
            return s, record(s)
        return jax.lax.scan(body, state, jax.random.split(key, steps))
    return rollout
