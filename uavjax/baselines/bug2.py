"""3DBUG2: the classical Bug2 planner adapted to 3-D (the paper's baseline), in JAX.

Per leg (one target, or one waypoint of the list): first the altitude, hovering in place
until the vehicle is at the target's height; then planar Bug2 with the full 1080-beam scan:

* GOAL: head for the target along the m-line (the straight line from where the leg began
  to the target); when an obstacle stands in the corridor ahead, remember the hit point's
  distance to the target and switch to
* FOLLOW: follow the obstacle's boundary at a fixed clearance, keeping it on the side chosen
  at the hit (the side away from the target), until the vehicle is back on the m-line,
  closer to the target than at the hit, and the corridor to the target is clear; then GOAL
  again.

The altitude is held on the target's height throughout. Commands go through the same
action interface as the learners' (`env.step` scales [-1, 1]^3 to the same limits), so the
vehicle flies the same dynamics in the same wind. Everything is per trial and pure, so a
batch of trials is a `jax.vmap` (`make_policy`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from uavjax.envs import controller, faults, lidar, variation
from uavjax.envs.navigation import UAVNavEnv, wrap_angle

NUM_BEAMS = 1080
ALTITUDE, GOAL, FOLLOW = 0, 1, 2


@dataclasses.dataclass(frozen=True)
class Bug2Config:
    """Gains and distances of the planner (metres, radians, seconds)."""

    altitude_tolerance: float = 0.1
    """ALTITUDE ends when the height error is below this."""
    climb_gain: float = 1.0
    """Climb rate per metre of height error (clipped to the climb limit)."""
    corridor_half_width: float = 0.75
    """Half width of the corridor to the target that must be free (collision range 0.5 m)."""
    block_distance: float = 1.1
    """An obstacle in the corridor nearer than this blocks the way (GOAL -> FOLLOW)."""
    follow_distance: float = 1.0
    """Clearance kept from the boundary while following it."""
    follow_gain: float = 1.0
    """Heading correction in rad per metre of clearance error (clipped to +-0.6 rad)."""
    front_sector: float = 0.35
    """While following, returns up to this far (rad) past the nose on the free side count."""
    mline_tolerance: float = 0.3
    """On the m-line: closer to it than this."""
    leave_margin: float = 0.25
    """Leave the boundary only this much closer to the target than at the hit point."""


@struct.dataclass
class Bug2State:
    """Per trial: the planner's memory."""

    mode: jnp.ndarray  # ALTITUDE, GOAL or FOLLOW
    target: jnp.ndarray  # (3,) the target of the current leg (NaN before the first step)
    leg_start: jnp.ndarray  # (2,) where the leg began: the m-line runs from here to the target
    hit_distance: jnp.ndarray  # planar distance to the target at the last hit point
    side: jnp.ndarray  # +1: boundary on the left, -1: on the right


def initial_state(batch_shape: tuple[int, ...] = ()) -> Bug2State:
    full = lambda shape, v: jnp.full(batch_shape + shape, v, jnp.float32)  # noqa: E731
    return Bug2State(mode=jnp.full(batch_shape, ALTITUDE, jnp.int32),
                     target=full((3,), jnp.nan), leg_start=full((2,), 0.0),
                     hit_distance=full((), jnp.inf), side=full((), 1.0))


def _in_corridor(ranges, angles, heading, length, half_width, max_range):
    """Which beams' returns lie in the corridor of `half_width` from the vehicle towards
    `heading` (body frame), up to `length` ahead."""
    rel = angles - heading
    along, across = ranges * jnp.cos(rel), ranges * jnp.sin(rel)
    return (ranges < max_range) & (along > 0) & (along < length) & (jnp.abs(across) < half_width)


def plan(env: UAVNavEnv, cfg: Bug2Config, pos, yaw, target, ranges, state: Bug2State):
    """One control step of one trial -> (action in [-1, 1]^3, new Bug2State).

    `ranges` is the 1080-beam scan over the lidar's field of view (`env.scan(data, 1080)`).
    """
    ec = env.config
    angles = jnp.asarray(lidar.beam_angles(ranges.shape[0], ec.lidar_fov_deg))

    # A new target (episode start or the next waypoint) begins a new leg.
    new_leg = ~jnp.all(state.target == target)
    state = jax.tree.map(
        lambda fresh, old: jnp.where(new_leg, fresh, old),
        Bug2State(mode=jnp.int32(ALTITUDE), target=target, leg_start=pos[:2],
                  hit_distance=jnp.float32(jnp.inf), side=jnp.float32(1.0)), state)

    rel = target - pos
    planar = jnp.linalg.norm(rel[:2])
    heading = wrap_angle(jnp.arctan2(rel[1], rel[0]) - yaw)  # body frame
    climb = jnp.clip(cfg.climb_gain * rel[2], -ec.max_climb, ec.max_climb)

    # Mode transitions.
    ahead = _in_corridor(ranges, angles, heading, jnp.minimum(cfg.block_distance, planar),
                         cfg.corridor_half_width, ec.max_range)
    blocked = jnp.any(ahead)
    clear = ~jnp.any(_in_corridor(ranges, angles, heading, planar, cfg.corridor_half_width,
                                  ec.max_range))
    line = target[:2] - state.leg_start
    offset = pos[:2] - state.leg_start
    to_mline = jnp.abs(line[0] * offset[1] - line[1] * offset[0]) / jnp.maximum(
        jnp.linalg.norm(line), 1e-6)
    # At a hit, follow with the blocking obstacle on the side where its nearest return lies
    # relative to the target direction (so the vehicle turns away from it).
    hit_beam = jnp.argmin(jnp.where(ahead, ranges, jnp.inf))
    side = jnp.where(wrap_angle(angles[hit_beam] - heading) >= 0, 1.0, -1.0)

    mode = state.mode
    at_height = jnp.abs(rel[2]) < cfg.altitude_tolerance
    start_follow = (mode == GOAL) & blocked
    leave = ((mode == FOLLOW) & clear & (to_mline < cfg.mline_tolerance)
             & (planar < state.hit_distance - cfg.leave_margin))
    mode = jnp.where((mode == ALTITUDE) & at_height, GOAL, mode)
    mode = jnp.where(start_follow, FOLLOW, mode)
    mode = jnp.where(leave, GOAL, mode)
    state = state.replace(
        mode=mode.astype(jnp.int32),
        hit_distance=jnp.where(start_follow, planar, state.hit_distance),
        side=jnp.where(start_follow, side, state.side))

    # Commands: forward speed, climb rate, yaw change (the env's units). The boundary is the
    # nearest return on the followed side (and a little ahead), so an obstacle on the
    # other side of a passage does not take over.
    followed = jnp.where(state.side * angles > -cfg.front_sector, ranges, jnp.inf)
    nearest = jnp.argmin(followed)
    obstacle_angle, obstacle_range = angles[nearest], ranges[nearest]
    turn_goal = heading
    tangent = obstacle_angle - state.side * jnp.pi / 2
    correction = jnp.clip(cfg.follow_gain * (obstacle_range - cfg.follow_distance), -0.6, 0.6)
    turn_follow = wrap_angle(tangent + state.side * correction)
    turn = jnp.where(mode == FOLLOW, turn_follow, turn_goal)
    speed = ec.max_speed * jnp.clip(1.0 - jnp.abs(turn) / (jnp.pi / 3), 0.0, 1.0)
    speed = jnp.where(mode == ALTITUDE, 0.0, speed)
    dyaw = jnp.clip(turn, -ec.max_dyaw, ec.max_dyaw)
    action = jnp.array([2.0 * speed / ec.max_speed - 1.0, climb / ec.max_climb,
                        dyaw / ec.max_dyaw])
    return jnp.clip(action, -1.0, 1.0), state


def make_policy(env: UAVNavEnv, cfg: Bug2Config = Bug2Config()):
    """`policy(values, state, carry) -> (actions, carry)` over a batch of env states, in the
    interface of `uavjax.evaluation.make_rollout`, and its `initial_carry(batch_shape)`. It
    meets the env's sensor faults (uavjax.envs.faults) on its own scan and target, their
    magnitudes read from `values` (uavjax.envs.variation.values of an env of `env`'s
    structure; None: `env`'s own): one compiled policy flies every value of a fault, as one
    compiled flight does (uavjax.evaluation.Flight)."""
    ec = env.config
    faulty, on = faults.active(ec), variation.on(ec)
    # the observation's stuck beam is this beam of the scan (the same direction)
    stuck_index = None if ec.stuck_beam is None else ec.stuck_beam * NUM_BEAMS // ec.num_beams

    def one(data, info, carry, config):
        pos = env.position(data)
        yaw = controller.yaw_of(env.quaternion(data))
        ranges = env.scan(data, NUM_BEAMS, env.model(info))  # the env's own obstacles
        target = info["target"]
        if faulty:  # the env's sensor faults on BUG2's own scan and target
            ranges, rel = faults.sense(faults.key(info["rng"]), ranges, target - pos,
                                       info.get("stuck_range"), config, stuck_index, on)
            target = pos + rel
        return plan(env, cfg, pos, yaw, target, ranges, carry)

    def policy(values, state, carry):
        config = ec if values is None else variation.replace(ec, values)
        return jax.vmap(lambda d, i, c: one(d, i, c, config))(state.pipeline_state,
                                                              state.info, carry)

    return policy, initial_state
