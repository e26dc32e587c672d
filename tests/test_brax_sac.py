"""brax's own SAC trains on the uavjax env unchanged (through brax's Env interface)."""

import functools

import jax
import numpy as np
import pytest
from brax.training.agents.sac import networks as sac_networks
from brax.training.agents.sac import train as sac

import uavjax.envs as envs

pytestmark = pytest.mark.slow  # brax's own SAC compiles for about a minute


def test_brax_sac_runs_on_our_env():
    env = envs.make(scenario=1, task="nav", wind=True)
    progress = []
    make_policy, params, metrics = sac.train(
        environment=env,
        num_timesteps=256,
        episode_length=20,
        wrap_env_fn=envs.wrap_for_training,
        num_envs=4,
        num_eval_envs=4,
        batch_size=16,
        min_replay_size=32,
        max_replay_size=1024,
        num_evals=1,  # one evaluation, after training (brax compiles each one anew)
        seed=0,
        network_factory=functools.partial(sac_networks.make_sac_networks,
                                          hidden_layer_sizes=(16, 16)),
        progress_fn=lambda step, m: progress.append((step, m)),
    )
    assert len(progress) == 1 and progress[-1][0] >= 256
    for key in ("eval/episode_reward", "training/critic_loss", "training/actor_loss"):
        assert np.isfinite(float(progress[-1][1][key])), key
    policy = make_policy(params, deterministic=True)
    state = env.reset(jax.random.PRNGKey(0))
    action, _ = policy(state.obs, jax.random.PRNGKey(1))
    assert action.shape == (3,) and bool(np.all(np.abs(action) <= 1.0))
