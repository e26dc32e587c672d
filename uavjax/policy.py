"""`load_policy(run_dir[, step])`: a trained actor (of a run, or a shipped agent by name) as a
jitted function, without the training code."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Callable

import jax
import jax.numpy as jnp

from uavjax import checkpoint, zoo
from uavjax.agents.config import TrainConfig
from uavjax.agents.learner import make_agent
from uavjax.envs import observation


@dataclasses.dataclass(frozen=True)
class Policy:
    """`policy(obs, carry) -> (action, carry)`, deterministic and jitted.

    `obs` is the env's observation (26,) or a batch (n, 26) (uavjax.envs.observation);
    `action` is in [-1, 1]^3, ready
    for `env.step`. Start every episode from `policy.initial_carry()` (or
    `initial_carry((n,))` for a batch); an MLP policy's carry is the empty tuple.
    """

    config: TrainConfig
    params: Any
    apply: Callable
    initial_carry: Callable[..., Any]
    obs_size: int
    step: int | None = None
    """The checkpoint it came from (None: params given directly, `make_policy`)."""

    @property
    def signature(self) -> tuple:
        """What `apply` computes, apart from the params: policies of equal signatures (runs
        of one approach and widths, whatever their seed, length or world) share compiled
        code (uavjax.protocol's rollouts)."""
        return signature(self.config)

    def __call__(self, obs: jnp.ndarray, carry: Any = None):
        if jnp.shape(obs)[-1] != self.obs_size:
            raise ValueError(f"this policy takes observations of size {self.obs_size}, got "
                             f"shape {jnp.shape(obs)}")
        if carry is None:
            carry = self.initial_carry(jnp.shape(obs)[:-1])
        return self.apply(self.params, obs, carry)


def load_policy(run_dir: str | Path, step: int | None = None) -> Policy:
    """The actor of a run directory's checkpoint `step` (default the latest; a run trained
    with `keep_checkpoints` holds every one), or of the shipped agent of that name
    (uavjax.zoo: `load_policy("3DDC-D-s2")`); `checkpoint.CheckpointError` (one line) if
    unusable."""
    run_dir = zoo.resolve(run_dir)
    step = checkpoint.latest_step(run_dir) if step is None else step
    config = checkpoint.read_config(run_dir, step)
    agent = make_agent(config)
    template, _ = jax.eval_shape(agent.init, jax.random.PRNGKey(0))
    params = checkpoint.restore_policy(run_dir, template.actor, step)
    return dataclasses.replace(make_policy(config, params), step=step)


def signature(config: TrainConfig) -> tuple:
    """The fields of a config that the deterministic policy of its actor depends on: the
    head (SAC's Gaussian mode or a tanh), the network and its widths, the matmul dtype,
    the memoryless LSTM, and the observation's size and scale (from the env)."""
    return (config.algo == "sac", config.net, config.memoryless, config.lstm_size,
            config.mlp_hidden, config.matmul_dtype, observation.size(config.env),
            tuple(observation.scale(config.env)))


def make_policy(config: TrainConfig, params: Any) -> Policy:
    """The deterministic policy of a resolved config's actor with these actor params."""
    agent = make_agent(config)

    @jax.jit
    def apply(params, obs, carry):
        return agent.act(params, obs, carry, jax.random.PRNGKey(0), explore=False)

    return Policy(config=config, params=params, apply=apply,
                  initial_carry=agent.initial_carry, obs_size=observation.size(config.env))
