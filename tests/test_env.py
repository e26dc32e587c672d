"""Observation layout, vectorised use, tracing, determinism, target sampling, bad input."""

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import uavjax.envs as envs
from conftest import WRAPPED_ENVS, WRAPPED_LENGTH, jitted, wrapped
from uavjax.envs import observation_names


def test_observation_layout(calm1):
    env = calm1.env
    assert env.observation_size == 26 and env.action_size == 3
    names = observation_names()
    assert len(names) == 26 and names[20:] == [
        "prev_speed", "prev_climb", "prev_dyaw", "heading", "elevation", "distance"]
    s = calm1.reset(jax.random.PRNGKey(0))
    assert s.obs.shape == (26,)
    np.testing.assert_array_equal(s.obs[20:23], 0.0)  # no previous action at reset
    s = calm1.step(s, jnp.array([1.0, 0.5, -1.0]))
    np.testing.assert_allclose(s.obs[20:23], [0.25, 0.125, -0.25], atol=1e-6)


@pytest.mark.parametrize("target, heading, elevation", [
    ([3.0, 0.0, 2.5], 0.0, 0.0),
    ([0.0, 2.0, 2.5], np.pi / 2, 0.0),
    ([0.0, -2.0, 4.5], -np.pi / 2, np.pi / 4),
    ([1.0, 1.0, 2.5 - np.sqrt(2.0)], np.pi / 4, -np.pi / 4),
])
def test_heading_elevation_distance_by_hand(calm1, target, heading, elevation):
    env = calm1.env
    s = calm1.reset(jax.random.PRNGKey(0))
    obs = env._observe(s.data, jnp.zeros(20), jnp.asarray(target, jnp.float32), jnp.zeros(3))
    np.testing.assert_allclose(obs[23:], [heading, elevation,
                                          np.linalg.norm(np.subtract(target, [0, 0, 2.5]))],
                               atol=1e-5)


def test_heading_is_wrapped(calm1):
    env = calm1.env
    s = calm1.reset(jax.random.PRNGKey(0))
    # Vehicle yawed to +170 deg, target at -170 deg: relative heading is -20 deg, not 340.
    yaw = np.deg2rad(170.0)
    qpos = s.data.qpos.at[3:7].set(jnp.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)]))
    data = s.data.replace(qpos=qpos)
    t = np.deg2rad(-170.0)
    target = jnp.array([2 * np.cos(t), 2 * np.sin(t), 2.5], jnp.float32)
    obs = env._observe(data, jnp.zeros(20), target, jnp.zeros(3))
    np.testing.assert_allclose(obs[23], np.deg2rad(20.0), atol=1e-5)


@pytest.mark.slow
def test_no_nan_over_400_random_steps_of_64_envs(windy2):
    """Random commands in wind among the risers: 64 envs of at least 8 episodes each (a time
    limit of 50 steps) stay finite, through every crash and auto-reset."""
    reset, step = wrapped(windy2, WRAPPED_LENGTH)
    s = reset(jax.random.split(jax.random.PRNGKey(0), WRAPPED_ENVS))
    steps = 400
    actions = jax.random.uniform(jax.random.PRNGKey(1), (steps, WRAPPED_ENVS, 3), minval=-1,
                                 maxval=1)
    finite, done, nonfinite = [], [], []
    for action in actions:
        s = step(s, action)
        finite.append(jnp.all(jnp.isfinite(s.obs)))
        done.append(jnp.sum(s.done))
        nonfinite.append(jnp.sum(s.metrics["nonfinite"]))
    assert bool(jnp.all(jnp.stack(finite))) and float(sum(nonfinite)) == 0.0
    chex.assert_tree_all_finite(s.data.qpos)
    assert float(sum(done)) >= steps // WRAPPED_LENGTH * WRAPPED_ENVS  # episodes restart
    assert float(jnp.max(jnp.abs(s.info["wind"]))) <= 0.175


def test_reset_and_step_trace_once():
    # windy2's env afresh: its programs are the fixture's (one compile for both: the cache)
    env = envs.make(scenario=2, task="nav", wind=True)
    reset = jax.jit(chex.assert_max_traces(env.reset, n=1))
    step = jax.jit(chex.assert_max_traces(env.step, n=1))
    s = reset(jax.random.PRNGKey(0))
    for k in range(3):
        s = step(s, jnp.array([0.5, 0.1 * k, -0.2]))
    reset(jax.random.PRNGKey(1))


def test_same_seed_same_trajectory(windy2):
    def run(seed):
        s = windy2.reset(jax.random.PRNGKey(seed))
        out = []
        for k in range(5):
            s = windy2.step(s, jnp.array([0.5, -0.2, 0.3]))
            out.append(np.asarray(s.data.qpos))
        return np.array(out)
    a, b, c = run(0), run(0), run(1)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_targets_respect_the_sampling_rules(windy2):
    env = windy2.env
    targets = np.asarray(jax.jit(jax.vmap(
        lambda k: env.reset(k).info["target"]))(jax.random.split(jax.random.PRNGKey(0), 2000)))
    assert np.all(np.abs(targets[:, :2]) <= 4.0)
    assert np.all((targets[:, 2] >= 0.5) & (targets[:, 2] <= 4.0))
    near_riser = np.all(np.abs(np.abs(targets[:, None, :2]) - 2.0) < 1.0, axis=-1)
    assert not near_riser.any()
    assert np.all(np.linalg.norm(targets - [0, 0, 2.5], axis=1) >= 1.0)
    assert len(np.unique(targets[:, 0])) == 2000
    # Spread over the arena: every quadrant is used.
    quadrants = {(x > 0, y > 0) for x, y in targets[:, :2]}
    assert len(quadrants) == 4


@pytest.mark.parametrize("target, blocked", [
    ((4.0, 4.0), True),    # straight through the riser at (2, 2)
    ((3.5, 2.5), True),    # passes 0.47 m from its centre: inside its 0.6 m radius
    ((2.0, 4.0), True),    # 0.89 m from the centre: 0.29 m from the surface, < 0.5
    ((3.0, 1.0), False),   # 1.26 m from the centre: 0.66 m from the surface
    ((4.0, 0.0), False),   # between two risers, 1.4 m from each surface
    ((1.0, 1.0), False),   # stops 0.81 m short of the surface (1.41 - 0.6)
])
def test_blocked_line_by_hand(windy2, target, blocked):
    """Scenario 2's risers (radius 0.6 at (+-2, +-2)) against the 0.5 m collision range."""
    start = jnp.array([0.0, 0.0, 2.5])
    assert bool(windy2.env.is_blocked(start, jnp.array([*target, 2.0]))) == blocked


def test_blocked_targets_weight_the_target_distribution():
    """blocked_targets p: a fraction p of the targets blocked, the rest uniform (so
    p + (1 - p) b blocked in all, b the uniform fraction), every sampling rule kept."""
    start = jnp.array([0.0, 0.0, 2.5])
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    fraction = {}
    for p in (0.0, 0.5, 1.0):
        env = envs.UAVNavEnv(envs.EnvConfig(scenario=2, wind=False, blocked_targets=p))
        targets = jax.jit(jax.vmap(lambda k: env._sample_target(k, start)))(keys)
        fraction[p] = float(jnp.mean(env.is_blocked(start, targets)))
        t = np.asarray(targets)
        assert not np.all(np.abs(np.abs(t[:, None, :2]) - 2.0) < 1.0, axis=-1).any()
        assert np.all(np.linalg.norm(t - [0, 0, 2.5], axis=1) >= 1.0)
    b = fraction[0.0]
    assert 0.3 < b < 0.45  # about the corners behind the risers
    assert fraction[1.0] > 0.998  # all but where none of the 32 candidates is blocked
    assert abs(fraction[0.5] - (0.5 + 0.5 * b)) < 0.04  # 5 sigma at 4 000 draws
    # The paper's distribution is untouched: the same targets as the default env.
    default = envs.UAVNavEnv(envs.EnvConfig(scenario=2, wind=False))
    zero = envs.UAVNavEnv(envs.EnvConfig(scenario=2, wind=False, blocked_targets=0.0))
    np.testing.assert_array_equal(default._sample_target(keys[0], start),
                                  zero._sample_target(keys[0], start))


@pytest.mark.slow
def test_blocked_targets_in_random_worlds():
    """Blocked by each env's own layout: 17 % of uniform targets, 78 % at p = 1 (a layout
    whose 32 candidates hold no blocked one keeps a uniform target)."""
    fraction = []
    for p in (0.0, 1.0):
        env = envs.UAVNavEnv(envs.EnvConfig(scenario="random", wind=False,
                                            num_pillars=(4, 8), blocked_targets=p))
        def drawn(key):  # what the test reads of a reset (XLA leaves out the rest)
            s = env.reset(key)
            return env.position(s.data), s.info["target"], s.info["layout"]

        starts, targets, layouts = jax.jit(jax.vmap(drawn))(
            jax.random.split(jax.random.PRNGKey(1), 256))
        fraction.append(float(jnp.mean(jax.vmap(env.is_blocked)(starts, targets, layouts))))
    assert fraction[0] < 0.3 and fraction[1] > 0.7, fraction


def test_random_start_option():
    j = jitted(2, "nav", False, random_start=True)
    starts = [np.asarray(j.reset(jax.random.PRNGKey(k)).data.qpos[:4]) for k in range(5)]
    assert len({tuple(np.round(s, 4)) for s in starts}) == 5
    for s in starts:
        assert 1.5 <= s[2] <= 3.5


@pytest.mark.parametrize("kwargs, message", [
    (dict(scenario=3), "unknown scenario"),
    (dict(task="race"), "unknown task"),
    (dict(episode_length=-5), "episode_length must be a positive integer"),
    (dict(physics_dt=0.03), "whole multiple"),
    (dict(num_beams=0), "num_beams"),
    (dict(flying_speed=3), "unknown environment option"),
    (dict(blocked_targets=1.5), "blocked_targets must be a fraction"),
    (dict(scenario=1, blocked_targets=0.5), "blocked_targets needs obstacles"),
    (dict(task="waypoint", blocked_targets=0.5), "blocked_targets needs obstacles"),
])
def test_bad_arguments_are_clear_errors(kwargs, message):
    with pytest.raises(ValueError, match=message):
        envs.make(**kwargs)


def test_malformed_and_missing_mjcf(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body name='quadrotor'></worldbody>")
    with pytest.raises(ValueError, match="malformed MJCF"):
        envs.make(xml_path=str(bad))
    with pytest.raises(ValueError, match="not found"):
        envs.make(xml_path=str(tmp_path / "missing.xml"))
    no_drone = tmp_path / "empty.xml"
    no_drone.write_text("<mujoco><worldbody><geom type='plane' size='1 1 1'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="no body named 'quadrotor'"):
        envs.make(xml_path=str(no_drone))


def test_scenes_load_in_mujoco():
    import mujoco

    from uavjax.envs.scene import scene_path
    for scenario, risers in [(1, 0), (2, 4)]:
        m = mujoco.MjModel.from_xml_path(str(scene_path(scenario)))
        names = [m.geom(i).name for i in range(m.ngeom)]
        assert sum(n.startswith("riser") for n in names) == risers
        assert {"floor", "wall_px", "wall_nx", "wall_py", "wall_ny"} <= set(names)
        assert m.nu == 4 and abs(m.body("quadrotor").mass[0] - 1.93) < 1e-9
