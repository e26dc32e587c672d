"""Reward and termination, each case constructed by hand (docs/design.md, "Reward")."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import WRAPPED_ENVS, WRAPPED_LENGTH, jitted, wrapped
from uavjax.envs import WAYPOINTS

HOVER = jnp.array([-1.0, 0.0, 0.0])  # zero speed, zero climb, zero yaw change


def place(j, state, pos, target=None, waypoint=None):
    """The state with the vehicle at rest at `pos` (yaw 0) and, optionally, a new target."""
    qpos = state.data.qpos.at[:3].set(jnp.asarray(pos, jnp.float32))
    info = dict(state.info)
    if target is not None:
        info["target"] = jnp.asarray(target, jnp.float32)
    if waypoint is not None:
        info["waypoint"] = jnp.int32(waypoint)
    return state.replace(pipeline_state=state.data.replace(qpos=qpos), info=info)


@pytest.fixture(scope="module")
def nav1(calm1):
    return calm1, calm1.reset(jax.random.PRNGKey(0))


def test_free_flight_gives_nothing(nav1):
    j, s = nav1
    out = j.step(place(j, s, [0, 0, 2.5], target=[3, 3, 3]), HOVER)
    assert float(out.reward) == 0.0 and float(out.done) == 0.0
    assert float(out.metrics["collision"]) == 0.0 and float(out.metrics["success"]) == 0.0


def test_arrival(nav1):
    j, s = nav1
    out = j.step(place(j, s, [1.0, -1.0, 2.0], target=[1.3, -1.0, 2.2]), HOVER)
    assert float(out.reward) == 100.0
    assert float(out.done) == 1.0 and float(out.metrics["success"]) == 1.0
    assert float(out.metrics["reward/arrival"]) == 100.0


def test_not_yet_arrived(nav1):
    j, s = nav1
    out = j.step(place(j, s, [1.0, -1.0, 2.0], target=[1.6, -1.0, 2.0]), HOVER)
    assert float(out.reward) == 0.0 and float(out.done) == 0.0


def test_collision_by_lidar_wall(nav1):
    j, s = nav1
    out = j.step(place(j, s, [4.55, 0.0, 2.5], target=[-3, 0, 2.5]), HOVER)
    assert float(jnp.min(out.obs[:20])) < 0.5
    assert float(out.reward) == -10.0 and float(out.done) == 1.0
    assert float(out.metrics["collision"]) == 1.0 and float(out.metrics["success"]) == 0.0


def test_collision_by_lidar_riser(windy2):
    j = windy2  # one step of wind moves the vehicle by under 2 cm
    s = j.reset(jax.random.PRNGKey(0))
    # 0.3 m from the riser at (2, 2) (radius 0.6), which is to the vehicle's left.
    out = j.step(place(j, s, [2.0, 1.1, 2.5], target=[-3, -3, 2.5]), HOVER)
    assert 0.2 < float(jnp.min(out.obs[:20])) < 0.5
    assert float(out.reward) == -10.0 and float(out.done) == 1.0
    # The same spot in the empty arena is free.
    j1 = jitted(1, "nav", False)
    s1 = j1.reset(jax.random.PRNGKey(0))
    free = j1.step(place(j1, s1, [2.0, 1.1, 2.5], target=[-3, -3, 2.5]), HOVER)
    assert float(free.done) == 0.0


@pytest.mark.parametrize("z", [0.15, 4.85])
def test_collision_by_altitude(nav1, z):
    j, s = nav1
    out = j.step(place(j, s, [0.0, 0.0, z], target=[3, 3, 2.5]), HOVER)
    assert float(out.reward) == -10.0 and float(out.done) == 1.0


def test_collision_beats_arrival(nav1):
    j, s = nav1
    out = j.step(place(j, s, [0.0, 0.0, 0.15], target=[0.0, 0.0, 0.4]), HOVER)
    assert float(out.reward) == -10.0 and float(out.metrics["success"]) == 0.0


@pytest.mark.slow
def test_time_limit_is_truncation_not_termination(windy2):
    """Hovering in wind (it drifts under 1 m in the 10 s limit): every episode reaches the
    limit, which is a truncation; the auto-reset then starts a new one."""
    reset, step = wrapped(windy2, WRAPPED_LENGTH)
    s = reset(jax.random.split(jax.random.PRNGKey(0), WRAPPED_ENVS))
    actions = jnp.tile(HOVER, (WRAPPED_ENVS, 1))
    first_targets = np.asarray(s.info["target"])
    for k in range(WRAPPED_LENGTH):
        s = step(s, actions)
        expect = 1.0 if k == WRAPPED_LENGTH - 1 else 0.0
        np.testing.assert_array_equal(s.done, expect)
        np.testing.assert_array_equal(s.info["truncation"], expect)
        np.testing.assert_array_equal(s.reward, 0.0)
    # Auto-reset: a new target and the vehicle back at the start, episode step back to 0.
    assert not np.any(np.all(np.isclose(np.asarray(s.info["target"]), first_targets), -1))
    np.testing.assert_allclose(np.asarray(s.data.qpos[:, :3]), [[0, 0, 2.5]] * WRAPPED_ENVS,
                               atol=1e-6)
    s = step(s, actions)
    np.testing.assert_array_equal(s.info["steps"], 1)
    np.testing.assert_array_equal(s.done, 0.0)


@pytest.mark.slow
def test_termination_is_not_truncation(windy2):
    reset, step = wrapped(windy2, WRAPPED_LENGTH)  # shared with the test above
    s = reset(jax.random.split(jax.random.PRNGKey(0), WRAPPED_ENVS))
    qpos = s.data.qpos.at[0, 2].set(0.15)  # env 0 below the altitude limit
    s = step(s.replace(pipeline_state=s.data.replace(qpos=qpos)),
             jnp.tile(HOVER, (WRAPPED_ENVS, 1)))
    np.testing.assert_array_equal(s.done, [1.0] + [0.0] * (WRAPPED_ENVS - 1))
    np.testing.assert_array_equal(s.info["truncation"], 0.0)
    # final_obs keeps the last observation of the finished episode.
    assert float(s.info["final_obs"][0, 25]) != float(s.obs[0, 25])


@pytest.mark.slow
@pytest.mark.parametrize("scenario", [2])  # scenario 1's list runs through the same code
def test_waypoints_advance_and_complete(scenario):
    j = jitted(scenario, "waypoint", False)
    wps = np.array(WAYPOINTS[scenario])
    s = j.reset(jax.random.PRNGKey(0))
    np.testing.assert_allclose(s.info["target"], wps[0])
    out = j.step(place(j, s, wps[0] + [0.2, 0, 0]), HOVER)
    assert float(out.reward) == 100.0 and float(out.done) == 0.0
    assert int(out.info["waypoint"]) == 1
    np.testing.assert_allclose(out.info["target"], wps[1])
    np.testing.assert_allclose(out.obs[25], np.linalg.norm(wps[1] - np.asarray(out.data.qpos[:3])),
                               rtol=1e-5)
    assert float(out.metrics["success"]) == 0.0
    last = len(wps) - 1
    end = j.step(place(j, out, wps[last], target=wps[last], waypoint=last), HOVER)
    assert float(end.reward) == 100.0 and float(end.done) == 1.0
    assert float(end.metrics["success"]) == 1.0 and int(end.info["waypoint"]) == len(wps)


@pytest.mark.slow
def test_auto_reset_is_a_full_reset_with_fresh_wind(windy2):
    """A finished env restarts exactly as `reset` with its own next key: new target, new wind."""
    reset, step = wrapped(windy2, WRAPPED_LENGTH)
    s = reset(jax.random.split(jax.random.PRNGKey(5), WRAPPED_ENVS))
    for _ in range(WRAPPED_LENGTH - 1):
        s = step(s, jnp.tile(HOVER, (WRAPPED_ENVS, 1)))
    rng_before = s.info["rng"]
    s = step(s, jnp.tile(HOVER, (WRAPPED_ENVS, 1)))
    np.testing.assert_array_equal(s.done, 1.0)
    keys = jax.vmap(lambda k: jax.random.fold_in(jax.random.split(k)[0], 1))(rng_before)
    fresh = jax.jit(jax.vmap(windy2.env.reset))(keys)
    np.testing.assert_array_equal(s.info["rng"], fresh.info["rng"])
    for key in ("target", "wind"):  # equal up to float32 rounding of another compilation
        np.testing.assert_allclose(s.info[key], fresh.info[key], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(s.obs, fresh.obs, rtol=1e-5, atol=1e-6)
    assert len({tuple(np.asarray(w)) for w in s.info["wind"]}) == WRAPPED_ENVS
