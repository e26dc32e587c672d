"""brax's own SAC trains through uavjax's env interface unchanged (brax's `Env`, our
`wrap_for_training` as its `wrap_env_fn`), in the stub env that has the real env's interface,
observation layout, metrics and info (brax's SAC on the MJX env at length:
benchmarks/brax_sac.py)."""

import functools

import jax
import numpy as np
import pytest
from brax.training.agents.sac import networks as sac_networks
from brax.training.agents.sac import train as sac

import uavjax.envs as envs
from stub_env import CONFIG, StubEnv

pytestmark = pytest.mark.slow  # brax's own SAC compiles its programs


def test_brax_sac_runs_on_our_env_interface():
    env = StubEnv(CONFIG)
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
