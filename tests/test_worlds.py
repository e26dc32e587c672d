"""Random worlds (scenario "random", uavjax.envs.worlds): the lidar against MuJoCo's C
mj_ray on random layouts, starts and targets never inside an obstacle, held-out world ids,
scenario 2 as a member of the family, and chained targets (`nav_targets`)."""

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

import uavjax.envs as envs
from test_lidar import c_ranges, random_poses
from uavjax.envs import scene, worlds
from uavjax.envs.config import OBSTACLE_CLEARANCE

N = 12  # layouts per test


def layouts(env):
    """The obstacle layouts that `env`'s resets draw from a batch of keys, jitted: the
    reset's own code, with its kinematics and lidar scan left out by XLA (nothing returned
    reads them), so that a test compiles a fraction of the reset."""
    return jax.jit(jax.vmap(lambda key: env.reset(key).info["layout"]))


@pytest.fixture(scope="module")
def world_env():
    env = envs.make(scenario="random", wind=False)
    return env, layouts(env)


def reference_model(layout, k: int) -> mujoco.MjModel:
    """MuJoCo's own compile of env k's layout (MjSpec: pos and size set, derived fields
    such as bounding radii recomputed by the compiler)."""
    spec = mujoco.MjSpec.from_file(str(scene.scene_path("random")))
    for i in range(worlds.PILLARS + worlds.BOXES):
        if not layout.active[k, i]:
            continue
        box = i >= worlds.PILLARS
        g = spec.geom(f"box_{i - worlds.PILLARS}" if box else f"pillar_{i}")
        x, y = (float(v) for v in layout.xy[k, i])
        r = float(layout.size[k, i])
        g.pos = [x, y, worlds.BOX_Z if box else worlds.PILLAR_Z]
        g.size = [r, r, worlds.BOX_HALF_HEIGHT] if box else [r, worlds.PILLAR_HALF_LENGTH, 0]
    return spec.compile()


class _Env:  # what c_ranges reads
    def __init__(self, model):
        self.mj_model = model


def test_lidar_matches_mj_ray_on_random_layouts(world_env):
    env = envs.make(scenario="random", wind=False, num_boxes=(1, 4))  # boxes too
    layout = jax.device_get(layouts(env)(jax.random.split(jax.random.PRNGKey(1), N)))
    assert np.all(worlds.count(layout) >= 1)
    data0 = mjx.make_data(env.mjx_model)

    @jax.jit
    def ranges(layout, qpos):
        model = env.model({"layout": layout})
        return env.scan(mjx.kinematics(model, data0.replace(qpos=qpos)), model=model)

    rng = np.random.default_rng(0)
    hits = 0
    for k in range(N):
        ref_model = reference_model(layout, k)
        one = jax.tree.map(lambda x: x[k], layout)
        poses = random_poses(rng, 40, 1)
        clear = np.asarray(worlds.clearance(one, jnp.asarray(poses[:, :2], jnp.float32)))
        poses = poses[clear > 0.3][:6]  # outside the obstacles
        for q in poses:
            ours = np.asarray(ranges(one, jnp.asarray(q, jnp.float32)))
            ref = c_ranges(_Env(ref_model), q, 20)
            np.testing.assert_allclose(ours, ref, atol=1e-3)
            hits += 1
    assert hits >= 4 * N


def test_starts_and_targets_keep_clear_of_every_obstacle():
    env = envs.make(scenario="random", wind=False, random_start=True, num_boxes=(0, 2))
    cfg = env.config
    state = jax.jit(jax.vmap(env.reset))(jax.random.split(jax.random.PRNGKey(2), 256))
    layout = jax.device_get(state.info["layout"])
    n = np.asarray(worlds.count(layout))
    pillars = layout.active[:, :worlds.PILLARS].sum(1)
    boxes = layout.active[:, worlds.PILLARS:].sum(1)
    assert pillars.max() <= 8 and boxes.max() <= 2 and n.min() >= 0 and len(np.unique(n)) > 5
    start = np.asarray(state.pipeline_state.qpos[:, :2])
    target = np.asarray(state.info["target"][:, :2])
    clear = jax.vmap(worlds.clearance)
    assert np.all(np.asarray(clear(layout, jnp.asarray(start))) > OBSTACLE_CLEARANCE)
    assert np.all(np.asarray(clear(layout, jnp.asarray(target))) > OBSTACLE_CLEARANCE)
    assert np.all(np.asarray(state.obs[:, :20]).min(1) > cfg.collision_range)  # no crash at t=0
    # obstacles inside the walls, and apart from each other
    a = layout.active
    reach = np.where(worlds.is_box(), layout.size * np.sqrt(2), layout.size)
    edge = np.abs(layout.xy) + layout.size[..., None]
    assert np.all(edge[a] <= worlds.WALL + 1e-5)
    d = np.linalg.norm(layout.xy[:, :, None] - layout.xy[:, None], axis=-1)
    apart = d > reach[:, :, None] + reach[:, None] - 1e-5
    both = a[:, :, None] & a[:, None] & ~np.eye(a.shape[1], dtype=bool)
    assert np.all(apart[both])
    assert np.all(layout.world < worlds.HELD_OUT)  # training's range


def test_held_out_world_ids_and_the_same_id_the_same_world(world_env):
    keys = jax.random.split(jax.random.PRNGKey(3), 64)
    train = world_env[1](keys)
    # held out, and never scenario 2's risers even where training would mix them in
    held_env = envs.make(scenario="random", wind=False, held_out_worlds=True, riser_worlds=1.0)
    held = layouts(held_env)(keys)
    assert np.all(np.asarray(train.world) < worlds.HELD_OUT)
    assert np.all(np.asarray(held.world) >= worlds.HELD_OUT)
    again = worlds.sample(held.world[5], (0, 8), (0.3, 0.8), (0, 0), (0.3, 0.6),
                          jnp.zeros(2), 0.8)
    np.testing.assert_array_equal(again.xy, held.xy[5])  # a layout is its world id's


def test_scenario_2_is_a_member_of_the_family(world_env):
    env = world_env[0]
    s2 = envs.make(scenario=2, wind=False)
    info = {"layout": worlds.risers()}  # all that the model of a random world reads
    data_r, data_2 = mjx.make_data(env.mjx_model), mjx.make_data(s2.mjx_model)
    poses = random_poses(np.random.default_rng(5), 30, 2)

    @jax.jit
    def both(qpos):
        model = env.model(info)
        a = env.scan(mjx.kinematics(model, data_r.replace(qpos=qpos)), model=model)
        b = s2.scan(mjx.kinematics(s2.mjx_model, data_2.replace(qpos=qpos)))
        return a, b

    for q in poses:
        a, b = both(jnp.asarray(q, jnp.float32))
        np.testing.assert_allclose(a, b, atol=1e-4)


def test_chained_targets_issue_a_new_target_on_arrival():
    env = envs.make(scenario=1, wind=False, nav_targets=3)
    assert env.num_targets == 3 and env.episode_length == 1500
    reset, step = jax.jit(env.reset), jax.jit(env.step)
    state = reset(jax.random.PRNGKey(6))
    targets = [np.asarray(state.info["target"])]
    for k in range(3):
        here = env.position(state.pipeline_state)
        state = state.replace(info={**state.info, "target": here})  # arrive now
        state = step(state, jnp.array([-1.0, 0.0, 0.0]))
        assert state.metrics["arrivals"] == 1
        if k < 2:
            assert state.done == 0 and state.metrics["success"] == 0
            new = np.asarray(state.info["target"])
            assert np.linalg.norm(new - np.asarray(here)) > 0.9  # a fresh one, not here
            targets.append(new)
    assert state.done == 1 and state.metrics["success"] == 1  # all three reached
    assert len({tuple(t) for t in targets}) == 3
    with pytest.raises(ValueError, match="nav_targets goes with the nav task"):
        envs.make(task="waypoint", nav_targets=2)
    with pytest.raises(ValueError, match="waypoints for scenarios 1 and 2 only"):
        envs.make(scenario="random", task="waypoint")


def test_one_target_is_the_paper_env_unchanged():
    """nav_targets=1 and scenarios 1, 2: the same numbers as before the random worlds (the
    rng is split as it was, and no layout enters the state)."""
    env = envs.make(scenario=2, wind=True)
    state = jax.jit(env.reset)(jax.random.PRNGKey(0))
    assert "layout" not in state.info
    assert dataclasses.replace(env.config, nav_targets=1) == env.config


def test_riser_worlds_mix_scenario_2_into_training(world_env):
    """A fraction `riser_worlds` of the training layouts are scenario 2's risers, the rest
    the family's own (held-out worlds never: test_held_out_world_ids_...)."""
    keys = jax.random.split(jax.random.PRNGKey(7), 256)
    plain = jax.device_get(world_env[1](keys))
    env = envs.make(scenario="random", wind=False, riser_worlds=0.5)
    mixed = jax.device_get(layouts(env)(keys))
    risers = jax.device_get(worlds.risers())
    is_risers = ((mixed.world == -1) & np.all(mixed.active == risers.active, axis=1)
                 & np.all(mixed.xy == risers.xy, axis=(1, 2))
                 & np.all(mixed.size[:, :4] == risers.size[:4], axis=1))
    assert 0.4 < is_risers.mean() < 0.6  # 256 draws of a fair coin
    assert not np.any(plain.world == -1)
    for field in ("xy", "size", "active", "world"):  # the others: the family's, unchanged
        np.testing.assert_array_equal(getattr(mixed, field)[~is_risers],
                                      getattr(plain, field)[~is_risers])
    with pytest.raises(ValueError, match="riser_worlds"):
        envs.make(scenario="random", riser_worlds=1.5)
