"""The gymnasium API (`make_gymnasium_vec`, `make_gymnasium`): gymnasium's own env checker,
SAME_STEP auto-reset with `final_obs`, seeding, and a few hundred random steps."""

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import uavjax.envs as envs

CALM = dict(scenario=1, wind=False, episode_length=30)  # short episodes: time-outs happen
N = 8


@pytest.fixture(scope="module")
def vec():
    return envs.make_gymnasium_vec(N, **CALM)


def test_single_env_passes_gymnasiums_checker():
    env = envs.make_gymnasium(**CALM)
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    for t in range(CALM["episode_length"]):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        if terminated or truncated:
            break
    assert terminated or truncated  # the time limit at the latest
    assert truncated == (not terminated and t + 1 == CALM["episode_length"])


def test_vector_env_random_steps_autoreset_and_seeding(vec):
    assert isinstance(vec, gymnasium.vector.VectorEnv)
    assert vec.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    assert vec.observation_space.shape == (8, 26) and vec.action_space.shape == (8, 3)
    obs, _ = vec.reset(seed=7)
    again, _ = vec.reset(seed=7)
    np.testing.assert_array_equal(obs, again)
    other, _ = vec.reset(seed=8)
    assert not np.allclose(obs, other)
    obs, _ = vec.reset(seed=7)
    vec.action_space.seed(0)
    ends = truncations = 0
    lengths = np.zeros(8, int)
    for _ in range(300):
        obs, reward, terminated, truncated, info = vec.step(vec.action_space.sample())
        lengths += 1
        assert obs.dtype == np.float32 and vec.observation_space.contains(obs)
        assert reward.shape == (8,) and not np.any(terminated & truncated)
        done = terminated | truncated
        if done.any():
            np.testing.assert_array_equal(info["_final_obs"], done)
            for i in np.flatnonzero(done):
                assert vec.single_observation_space.contains(info["final_obs"][i])
                assert not np.array_equal(info["final_obs"][i], obs[i])  # a new episode
                assert np.all(obs[i, 20:23] == 0)  # which starts from a zero command
            assert all(info["final_obs"][i] is None for i in np.flatnonzero(~done))
            outcome = info["final_info"]["success"] + info["final_info"]["collision"]
            assert np.all(outcome[terminated] >= 1) and np.all(outcome[~done] == 0)
            assert np.all(lengths[truncated] == CALM["episode_length"])
        ends += done.sum()
        truncations += truncated.sum()
        lengths[done] = 0
    assert ends >= 8 and truncations > 0  # every env went through auto-resets

    with pytest.raises(ValueError, match="shape"):
        vec.step(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="num_envs must be positive"):
        envs.make_gymnasium_vec(0, **CALM)


def test_vector_env_equals_the_jax_env(vec):
    """The numpy wrapper adds nothing: the same keys give the batched JAX env's numbers
    (the same programs: compiled once, for both)."""
    import jax

    obs, _ = vec.reset(seed=3)
    train_env = envs.wrap_for_training(envs.make(**CALM))
    state = jax.jit(train_env.reset)(jax.random.split(jax.random.PRNGKey(3), N))
    np.testing.assert_array_equal(obs, state.obs)
    action = np.full((N, 3), 0.3, np.float32)
    obs, reward, *_ = vec.step(action)
    state = jax.jit(train_env.step)(state, action)
    np.testing.assert_allclose(obs, state.obs, rtol=1e-6)
    np.testing.assert_allclose(reward, state.reward)
