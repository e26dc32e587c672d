"""Horizontal ring lidar from the quadrotor's lidar site, by `mjx.ray` (docs/design.md).

Beam k of n points at -fov/2 + k fov/n about the nose, in the body's x-y plane (so it tilts
with the vehicle, as a mounted sensor does). With fov 270 deg the 20-beam ring of the
observation is every 54th beam of the 1080-beam scan that BUG2 uses: the same code, another
beam count.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx


def beam_angles(num_beams: int, fov_deg: float = 270.0) -> np.ndarray:
    """Beam angles in rad about the nose, from -fov/2 in steps of fov/num_beams."""
    fov = np.deg2rad(fov_deg)
    return (-fov / 2 + fov * np.arange(num_beams) / num_beams).astype(np.float32)


def beam_directions(num_beams: int, fov_deg: float = 270.0) -> np.ndarray:
    """Unit beam directions (num_beams, 3) in the lidar site's frame."""
    a = beam_angles(num_beams, fov_deg)
    return np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)


def scan(
    mx: mjx.Model,
    data: mjx.Data,
    site_id: int,
    body_id: int,
    directions: np.ndarray,
    max_range: float,
) -> jnp.ndarray:
    """Ranges (num_beams,) from the site along `directions` (site frame); a miss reads max_range.

    `data` needs up-to-date kinematics (any mjx.step or mjx.kinematics output). Geoms of
    `body_id` (the vehicle itself) are not seen.
    """
    origin = data.site_xpos[site_id]
    world_dirs = jnp.asarray(directions) @ data.site_xmat[site_id].T
    dist = _distances(mx, data, origin, world_dirs, body_id)
    return jnp.where(dist < 0, max_range, jnp.minimum(dist, max_range))


@functools.partial(jax.jit, static_argnames="body_id")
def _distances(mx: mjx.Model, data: mjx.Data, origin: jnp.ndarray, world_dirs: jnp.ndarray,
               body_id: int) -> jnp.ndarray:
    """`mjx.ray`'s distance along each of `world_dirs` (-1: a miss); jitted once for the
    process, as the env's mjx.step (uavjax.envs.navigation), so that every program that
    reads the lidar of one scene reuses one trace of it."""
    return jax.vmap(lambda vec: mjx.ray(mx, data, origin, vec, bodyexclude=body_id)[0])(
        world_dirs)
