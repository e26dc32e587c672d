"""Random obstacle layouts (scenario "random"; docs/design.md, "Worlds").

mjcf/scenario_random.xml is scenario 1's arena with obstacle slots: `PILLARS` vertical
capsules (`pillar_<k>`) and `BOXES` full-height axis-aligned boxes (`box_<k>`). A layout
gives every slot a centre, a size and whether it is used; `model_fields` writes them into
one env's copy of the model's `geom_pos` and `geom_size` (unused slots stay parked behind
the walls, where the lidar never reaches), so `mjx.step` and `mjx.ray` see exactly that
env's layout, and one compiled step serves every layout.

A layout is a function of its integer world id (and of the fixed start, which it keeps
clear): training draws ids from [0, HELD_OUT), and an env with `held_out_worlds` (eval.py
--scenario random) from [HELD_OUT, 2 HELD_OUT), so an evaluation never flies a layout that
training could have drawn.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from uavjax.envs.config import RISER_CENTRES, RISER_RADIUS
from uavjax.errors import UsageError

PILLARS, BOXES = 8, 4
HELD_OUT = 2 ** 30
PILLAR_Z, PILLAR_HALF_LENGTH = 2.45, 3.15  # caps below the floor and above the ceiling
BOX_Z, BOX_HALF_HEIGHT = 2.5, 2.5
WALL = 4.9  # inner face of the walls
_CANDIDATES = 32  # centre candidates per slot


@struct.dataclass
class Layout:
    """One env's obstacles, slot by slot (pillars first, then boxes)."""

    xy: jnp.ndarray
    """(slots, 2) centres."""
    size: jnp.ndarray
    """(slots,) pillar radius or box half-width."""
    active: jnp.ndarray
    """(slots,) whether the slot is in the world."""
    world: jnp.ndarray
    """() the world id the layout was drawn from."""


def slot_ids(model: mujoco.MjModel) -> np.ndarray:
    """Geom ids of the slots, pillars first; ValueError when the model lacks them."""
    names = [f"pillar_{k}" for k in range(PILLARS)] + [f"box_{k}" for k in range(BOXES)]
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names]
    if min(ids) < 0:
        raise UsageError(f"a random-world MJCF needs geoms {names[0]}..{names[-1]}")
    return np.asarray(ids)


def is_box() -> np.ndarray:
    return np.arange(PILLARS + BOXES) >= PILLARS


def clearance(layout: Layout, xy: jnp.ndarray) -> jnp.ndarray:
    """Free x-y distance from the point(s) `xy` (..., 2) to the nearest obstacle surface
    (pillar: Euclidean; box: Chebyshev, boxes being axis-aligned squares); inf without
    obstacles."""
    d = xy[..., None, :] - layout.xy
    gap = jnp.where(is_box(), jnp.max(jnp.abs(d), axis=-1), jnp.linalg.norm(d, axis=-1))
    gap = gap - layout.size
    return jnp.min(jnp.where(layout.active, gap, jnp.inf), axis=-1)


def sample(world: jnp.ndarray, num_pillars, pillar_radius, num_boxes, box_half_size,
           keep_clear: jnp.ndarray | None, clear: float) -> Layout:
    """The layout of world id `world`: counts uniform in their ranges, sizes uniform in
    theirs, centres uniform inside the walls, placed slot by slot so that no two obstacles
    overlap (their circumscribed circles) and none comes within `clear` of `keep_clear`
    (an x-y point, the fixed start). A slot whose 32 candidate centres all fail is left
    out (the layout then has one obstacle fewer)."""
    key = jax.random.PRNGKey(world)
    k_np, k_nb, k_rp, k_rb, k_xy = jax.random.split(key, 5)
    n_p = jax.random.randint(k_np, (), num_pillars[0], num_pillars[1] + 1)
    n_b = jax.random.randint(k_nb, (), num_boxes[0], num_boxes[1] + 1)
    wanted = jnp.concatenate([jnp.arange(PILLARS) < n_p, jnp.arange(BOXES) < n_b])
    size = jnp.concatenate([
        jax.random.uniform(k_rp, (PILLARS,), minval=pillar_radius[0], maxval=pillar_radius[1]),
        jax.random.uniform(k_rb, (BOXES,), minval=box_half_size[0], maxval=box_half_size[1])])
    reach = jnp.where(is_box(), size * np.sqrt(2.0), size)  # circumscribed radius
    unit = jax.random.uniform(k_xy, (PILLARS + BOXES, _CANDIDATES, 2), minval=-1.0, maxval=1.0)
    candidates = unit * (WALL - size)[:, None, None]

    def place(placed, i):
        xy, active = placed
        c = candidates[i]  # (C, 2)
        dist = jnp.linalg.norm(c[:, None, :] - xy[None], axis=-1)  # (C, slots)
        ok = jnp.all(~active | (dist > reach[i] + reach), axis=1)
        if keep_clear is not None:
            ok &= jnp.linalg.norm(c - keep_clear, axis=1) > reach[i] + clear
        pick = jnp.argmax(ok)
        use = wanted[i] & ok[pick]
        return (xy.at[i].set(c[pick]), active.at[i].set(use)), None

    init = (jnp.zeros((PILLARS + BOXES, 2)), jnp.zeros((PILLARS + BOXES,), bool))
    (xy, active), _ = jax.lax.scan(place, init, jnp.arange(PILLARS + BOXES))
    return Layout(xy=xy, size=size, active=active, world=jnp.asarray(world, jnp.int32))


def risers() -> Layout:
    """Scenario 2's four risers as a layout (pillars of radius RISER_RADIUS at
    RISER_CENTRES; world id -1): scenario 2 as a member of the family."""
    slots = PILLARS + BOXES
    xy = np.zeros((slots, 2), np.float32)
    xy[:len(RISER_CENTRES)] = RISER_CENTRES
    return Layout(xy=jnp.asarray(xy), size=jnp.full((slots,), RISER_RADIUS, jnp.float32),
                  active=jnp.arange(slots) < len(RISER_CENTRES), world=jnp.int32(-1))


def model_fields(layout: Layout, geom_pos: jnp.ndarray, geom_size: jnp.ndarray,
                 ids: np.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """The model's (geom_pos, geom_size) with the layout's slots set; unused slots keep the
    model's own (parked) position."""
    box = is_box()
    z = jnp.where(box, BOX_Z, PILLAR_Z)
    pos = jnp.concatenate([layout.xy, z[:, None]], axis=1)
    pos = jnp.where(layout.active[:, None], pos, geom_pos[ids])
    size = jnp.stack([layout.size,
                      jnp.where(box, layout.size, PILLAR_HALF_LENGTH),
                      jnp.where(box, BOX_HALF_HEIGHT, 0.0)], axis=1)
    return geom_pos.at[ids].set(pos), geom_size.at[ids].set(size)


def count(layout: Layout) -> jnp.ndarray:
    """Obstacles in the world."""
    return jnp.sum(layout.active, axis=-1)
