"""Shared fixtures: fast compiles, a persistent JAX compilation cache and one jitted env
per setting."""

import os
import tempfile

# The tests spend most of their time compiling (the MJX step inside scans, the learners),
# and most of a compile is LLVM's optimisation. At -O1 instead of XLA:CPU's -O3 a compile
# takes about 35 % less time and the compiled programs run as fast (measured on this
# project's learning and long-rollout tests; -O0 compiles faster still but runs 3 times
# slower). Only the tests' processes (and the scripts they start) are affected; set before
# JAX starts its backend, and left alone where XLA_FLAGS already sets a level.
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = " ".join(
        [os.environ.get("XLA_FLAGS", ""), "--xla_backend_optimization_level=1"]).strip()
# One cache for the tests and the subprocesses they start (train.py, the sharded runs).
os.environ.setdefault("UAVJAX_JAX_CACHE",
                      os.path.join(tempfile.gettempdir(), "uavjax_jax_cache"))

import jax  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_compilation_cache_dir", os.environ["UAVJAX_JAX_CACHE"])
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)

import uavjax.envs as envs  # noqa: E402
from uavjax.agents.config import TrainConfig  # noqa: E402

# pytest-xdist (--dist loadfile --no-loadscope-reorder) hands each worker whole files in
# collection order, the next as a worker's file is down to its last two tests; started last,
# the longest files leave the other worker idle. These run first, longest first (by the
# cold suite's per-file times of 2026-12-25), the rest in their usual order. test_training
# and test_sharding start together: the sharded run's real-env reference is the td3
# learning run's initial state (tests/test_sharding.py), read from the cache where that run
# has compiled it first.
LONGEST_FIRST = ["test_training.py", "test_sharding.py", "test_dynamics.py", "test_eval.py",
                 "test_seeds.py", "test_env.py", "test_agents.py", "test_zoo.py",
                 "test_faults.py", "test_worlds.py", "test_video.py", "test_gymnasium.py",
                 "test_reward.py"]


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    # a stable sort: each file's tests keep their order
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))

# Scenario 1, no wind, targets 1-1.7 m from the start, 16 s episodes: an easy case that a
# short run learns (test_training) and train.py runs end to end (test_cli) with the same
# shapes, so that the two share one compiled trainer.
NEAR = envs.EnvConfig(scenario=1, wind=False, episode_length=80, target_xy_range=1.2,
                      target_z_range=(2.2, 2.8))


def learning_config(algo: str, **kw) -> TrainConfig:
    return TrainConfig(**{
        "algo": algo, "total_steps": 32_000, "num_envs": 16, "chunk_steps": 50,
        "updates_per_step": 4, "batch_size": 64, "seq_len": 4, "burn_in": 2,
        "buffer_size": 32_000, "learning_starts": 2_000, "eval_every": 16_000,
        "eval_episodes": 64, "mlp_hidden": 128, "actor_lr": 1e-3, "critic_lr": 1e-3,
        "env": NEAR, **kw})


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


_WRAPPED = {}
WRAPPED_LENGTH, WRAPPED_ENVS = 50, 64


def wrapped(j: Jitted, episode_length: int):
    """(reset, step) of `j.env` wrapped for training, jitted once per session (the tests of
    the wrappers share `wrapped(windy2, WRAPPED_LENGTH)` at `WRAPPED_ENVS` envs: one
    compile)."""
    key = (id(j), episode_length)
    if key not in _WRAPPED:
        env = envs.wrap_for_training(j.env, episode_length=episode_length)
        _WRAPPED[key] = (jax.jit(env.reset), jax.jit(env.step))
    return _WRAPPED[key]


@pytest.fixture(scope="session")
def calm1() -> Jitted:
    """Scenario 1, navigation, no wind."""
    return jitted(1, "nav", False)


@pytest.fixture(scope="session")
def windy2() -> Jitted:
    """Scenario 2, navigation, wind on."""
    return jitted(2, "nav", True)
