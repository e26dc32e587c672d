"""uavjax's env behind gymnasium's API (numpy in, numpy out), for PyTorch and other stacks.

- `UAVNavVectorEnv(num_envs, ...)` (`uavjax.envs.make_gymnasium_vec`): a
  `gymnasium.vector.VectorEnv` over the jitted batched env, with its time limit and
  auto-reset (`wrap_for_training`). Autoreset mode SAME_STEP: an env whose episode ended
  returns the first observation of its next episode, the last one in
  `info["final_obs"][i]` (mask `info["_final_obs"]`) and that episode's outcome in
  `info["final_info"]` ("success", "collision", "arrivals"), as gymnasium's own vector envs
  do in that mode. One `step` is one jitted call for all envs.
- `UAVNavGymEnv(...)` (`uavjax.envs.make_gymnasium`): one env as a `gymnasium.Env`, without
  auto-reset (what `gymnasium.utils.env_checker.check_env` checks).

`terminated` is an arrival at the last target, a collision or a non-finite state;
`truncated` the time limit. Needs the `gym` extra: `pip install -e ".[gym]"`.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import jax
import jax.numpy as jnp
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from uavjax.envs.config import EnvConfig
from uavjax.envs.navigation import UAVNavEnv
from uavjax.envs.wrappers import wrap_for_training

OUTCOMES = ("success", "collision", "arrivals")


def observation_space(config: EnvConfig) -> spaces.Box:
    """The bounds of one observation (uavjax.envs.observation): ranges in [0, max_range], the
    previous command within the command's limits, heading in [-pi, pi], elevation in
    [-pi/2, pi/2], distance >= 0."""
    n = config.num_beams
    low = [0.0] * n + [0.0, -config.max_climb, -config.max_dyaw, -np.pi, -np.pi / 2, 0.0]
    high = ([config.max_range] * n + [config.max_speed, config.max_climb, config.max_dyaw,
                                      np.pi, np.pi / 2, np.inf])
    return spaces.Box(np.array(low, np.float32), np.array(high, np.float32), dtype=np.float32)


def _keys(seed, num: int) -> jax.Array:
    if isinstance(seed, (list, tuple)):
        if len(seed) != num:
            raise ValueError(f"expected {num} seeds, got {len(seed)}")
        return jnp.stack([jax.random.PRNGKey(int(s)) for s in seed])
    return jax.random.split(jax.random.PRNGKey(int(seed)), num)


class UAVNavVectorEnv(gymnasium.vector.VectorEnv):
    """`num_envs` drones stepped together; see the module's doc."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int, env: UAVNavEnv | None = None):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be positive, got {num_envs}")
        self.env = env if env is not None else UAVNavEnv(EnvConfig())
        self.num_envs = int(num_envs)
        self.single_observation_space = observation_space(self.env.config)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.env.action_size,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        wrapped = wrap_for_training(self.env)  # the env's own time limit
        self._reset = jax.jit(wrapped.reset)
        self._step = jax.jit(wrapped.step)
        self._state = None
        self._next_seed = int(np.random.SeedSequence().generate_state(1)[0])

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None):
        super().reset(seed=seed[0] if isinstance(seed, (list, tuple)) else seed)
        if seed is None:
            seed, self._next_seed = self._next_seed, self._next_seed + 1
        self._state = self._reset(_keys(seed, self.num_envs))
        return np.array(self._state.obs), {}

    def step(self, actions):
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        actions = np.asarray(actions, np.float32)
        if actions.shape != self.action_space.shape:
            raise ValueError(f"expected actions of shape {self.action_space.shape}, got "
                             f"{actions.shape}")
        self._state = state = self._step(self._state, jnp.asarray(actions))
        s = jax.device_get(state)
        done = s.done > 0
        truncated = done & (s.info["truncation"] > 0)
        terminated = done & ~truncated
        info: dict[str, Any] = {}
        if done.any():
            final_obs = np.full(self.num_envs, None, dtype=object)
            for i in np.flatnonzero(done):
                final_obs[i] = np.array(s.info["final_obs"][i])
            info["final_obs"], info["_final_obs"] = final_obs, done
            info["final_info"] = {k: np.where(done, s.metrics[k], 0.0).astype(np.float32)
                                  for k in OUTCOMES}
            info["final_info"].update({f"_{k}": done for k in OUTCOMES})
            info["_final_info"] = done
        return (np.array(s.obs), np.asarray(s.reward, np.float32), terminated, truncated,
                info)


class UAVNavGymEnv(gymnasium.Env):
    """One drone as a `gymnasium.Env` (no auto-reset); see the module's doc."""

    metadata = {"render_modes": []}

    def __init__(self, env: UAVNavEnv | None = None):
        self.env = env if env is not None else UAVNavEnv(EnvConfig())
        self.observation_space = observation_space(self.env.config)
        self.action_space = spaces.Box(-1.0, 1.0, (self.env.action_size,), np.float32)
        self._reset = jax.jit(self.env.reset)
        self._step = jax.jit(self.env.step)
        self._state, self._t = None, 0
        self._next_seed = int(np.random.SeedSequence().generate_state(1)[0])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if seed is None:
            seed, self._next_seed = self._next_seed, self._next_seed + 1
        self._state, self._t = self._reset(jax.random.PRNGKey(int(seed))), 0
        return np.array(self._state.obs), {}

    def step(self, action):
        if self._state is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        action = np.asarray(action, np.float32).reshape(self.action_space.shape)
        self._state = state = self._step(self._state, jnp.asarray(action))
        self._t += 1
        s = jax.device_get(state)
        terminated = bool(s.done > 0)
        truncated = not terminated and self._t >= self.env.episode_length
        info = {k: float(s.metrics[k]) for k in OUTCOMES}
        return np.array(s.obs), float(s.reward), terminated, truncated, info
