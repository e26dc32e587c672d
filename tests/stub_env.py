"""A stub of UAVNavEnv for the fast tests (as brax's `envs/fast.py` is for brax): the real
interface, observation layout, metrics and info, at almost no cost to compile or run.

A point drone moves by its command each control period (no physics, no lidar: the lidar
slots read the distances to the four walls); its target is within 1.5 m of the start on
each axis (within `target_xy_range` in x and y where that is less); it arrives within
`arrival_radius` of its target and collides outside the arena or the altitude limits, with
the env's rewards.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from brax.envs.base import Env, State

from uavjax.agents.config import TrainConfig, approach_config
from uavjax.envs import observation
from uavjax.envs.config import EnvConfig

CONFIG = EnvConfig(scenario=1, wind=False, num_beams=4, episode_length=20)
ARENA = 4.9
# A tiny run in the stub: 4 chunks of 16 steps x 8 envs, checkpoints at 256 and 512 (the
# tests that train it share one compiled trainer).
SIZES = dict(total_steps=4 * 16 * 8, num_envs=8, chunk_steps=16, updates_per_step=1,
             batch_size=32, buffer_size=2048, learning_starts=64, eval_every=2 * 16 * 8,
             eval_episodes=8, mlp_hidden=32, stop_success=None, schedule=(), env=CONFIG)


def tiny(**fields) -> TrainConfig:
    """The config of an approach (algo and net among `fields`: its preset) at TINY's sizes."""
    return approach_config(**(SIZES | fields))


TINY = tiny()


class StubEnv(Env):
    def __init__(self, config: EnvConfig = CONFIG):
        self.config = config

    # Stubs of one config are interchangeable (training keeps a trainer per env).
    def __eq__(self, other) -> bool:
        return isinstance(other, StubEnv) and other.config == self.config

    def __hash__(self) -> int:
        return hash(self.config)

    observation_size = property(lambda self: observation.size(self.config))
    action_size = property(lambda self: 3)
    backend = property(lambda self: "stub")
    dt = property(lambda self: self.config.ctrl_dt)
    episode_length = property(lambda self: self.config.time_limit)
    num_targets = property(lambda self: 1)

    def varied(self, values: dict) -> StubEnv:
        return self  # (no sensor faults or vehicle ranges: UAVNavEnv.varied)

    def position(self, pipeline_state: jnp.ndarray) -> jnp.ndarray:
        return pipeline_state

    def pose(self, pipeline_state: jnp.ndarray) -> jnp.ndarray:
        return jnp.concatenate([pipeline_state, jnp.zeros(1)])  # the point drone faces +x

    def reset(self, rng: jax.Array) -> State:
        rng, key = jax.random.split(rng)
        start = jnp.asarray(self.config.start, jnp.float32)
        # within 1.5 m of the start on each axis; nearer in x, y where target_xy_range is
        # (the factor is exactly 1 otherwise)
        near = jnp.minimum(1.0, self.config.target_xy_range / 1.5)  # (traced in a schedule)
        target = start + jax.random.uniform(key, (3,), minval=-1.5, maxval=1.5) * jnp.array(
            [near, near, 1.0])
        zero = jnp.zeros(())
        metrics = {"reward/arrival": zero, "reward/collision": zero, "success": zero,
                   "collision": zero, "arrivals": zero,
                   "distance": jnp.linalg.norm(target - start), "nonfinite": zero}
        info = {"target": target, "waypoint": jnp.zeros((), jnp.int32), "wind": jnp.zeros(3),
                "prev_action": jnp.zeros(3), "rng": rng}
        return State(start, self._observe(start, target, jnp.zeros(3)), zero, zero, metrics,
                     info)

    def step(self, state: State, action: jax.Array) -> State:
        cfg = self.config
        a = jnp.clip(action, -1.0, 1.0)
        pos = state.pipeline_state + a * cfg.max_speed * cfg.ctrl_dt * 4
        target = state.info["target"]
        dist = jnp.linalg.norm(target - pos)
        collided = ((jnp.max(jnp.abs(pos[:2])) > ARENA) | (pos[2] < cfg.min_altitude)
                    | (pos[2] > cfg.max_altitude))
        arrived = (dist < cfg.arrival_radius) & ~collided
        f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
        r_arrival = f32(jnp.where(arrived, cfg.arrival_reward, 0.0))
        r_collision = f32(jnp.where(collided, cfg.collision_reward, 0.0))
        obs = self._observe(pos, target, a)
        nonfinite = ~jnp.all(jnp.isfinite(obs))
        metrics = {**state.metrics, "reward/arrival": r_arrival,
                   "reward/collision": r_collision, "success": f32(arrived),
                   "collision": f32(collided), "arrivals": f32(arrived), "distance": dist,
                   "nonfinite": f32(nonfinite)}
        rng, _ = jax.random.split(state.info["rng"])
        info = {**state.info, "prev_action": a, "rng": rng}
        return state.replace(pipeline_state=pos, obs=jnp.where(nonfinite, 0.0, obs),
                             reward=r_arrival + r_collision,
                             done=f32(collided | arrived | nonfinite), metrics=metrics,
                             info=info)

    def _observe(self, pos, target, prev_action) -> jnp.ndarray:
        walls = jnp.array([ARENA - pos[0], ARENA - pos[1], ARENA + pos[0], ARENA + pos[1]])
        ranges = jnp.resize(walls, (self.config.num_beams,))
        rel = target - pos
        horizontal = jnp.linalg.norm(rel[:2])
        return jnp.concatenate([ranges, prev_action, jnp.stack([
            jnp.arctan2(rel[1], rel[0]), jnp.arctan2(rel[2], horizontal),
            jnp.linalg.norm(rel)])])
