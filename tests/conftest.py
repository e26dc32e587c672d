"""Shared fixtures: a persistent JAX compilation cache and one jitted env per setting."""

import os
import tempfile

import jax
import pytest

jax.config.update("jax_compilation_cache_dir",
                  os.environ.get("UAVJAX_JAX_CACHE",
                                 os.path.join(tempfile.gettempdir(), "uavjax_jax_cache")))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

import uavjax.envs as envs  # noqa: E402


class Jitted:
    """An env with its reset/step/physics/scan jitted once for the whole session."""

    def __init__(self, env):
        self.env = env
        self.reset = jax.jit(env.reset)
        self.step = jax.jit(env.step)
        self.physics = jax.jit(env.physics)
        self.setpoint = jax.jit(env.setpoint)


_CACHE = {}


def jitted(scenario=1, task="nav", wind=False, **kw) -> Jitted:
    key = (scenario, task, wind, tuple(sorted(kw.items())))
    if key not in _CACHE:
        _CACHE[key] = Jitted(envs.make(scenario=scenario, task=task, wind=wind, **kw))
    return _CACHE[key]


@pytest.fixture(scope="session")
def calm1() -> Jitted:
    """Scenario 1, navigation, no wind."""
    return jitted(1, "nav", False)


@pytest.fixture(scope="session")
def windy2() -> Jitted:
    """Scenario 2, navigation, wind on."""
    return jitted(2, "nav", True)
