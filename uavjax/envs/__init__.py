"""uavjax environments: `make(scenario, task, wind, **overrides)` and the training wrappers."""

from uavjax.envs.config import SCENARIOS, TASKS, WAYPOINTS, EnvConfig, make_config
from uavjax.envs.navigation import State, UAVNavEnv
from uavjax.envs.observation import names as observation_names
from uavjax.envs.wrappers import AutoResetWrapper, random_rollout, wrap_for_training


def make(scenario: int = 2, task: str = "nav", wind: bool = True, **overrides) -> UAVNavEnv:
    """The navigation environment; bad arguments raise a one-line ValueError.

    Example: `make(scenario=2, task="waypoint", wind=True, episode_length=1000)`.
    Overrides are any `EnvConfig` field.
    """
    return UAVNavEnv(make_config(scenario=scenario, task=task, wind=wind, **overrides))


def make_gymnasium_vec(num_envs: int, scenario: int = 2, task: str = "nav", wind: bool = True,
                       **overrides):
    """`num_envs` drones as a `gymnasium.vector.VectorEnv` (numpy in and out, SAME_STEP
    auto-reset, `info["final_obs"]`; uavjax.envs.gymnasium_env). Needs the `gym` extra."""
    from uavjax.envs.gymnasium_env import UAVNavVectorEnv

    return UAVNavVectorEnv(num_envs, make(scenario, task, wind, **overrides))


def make_gymnasium(scenario: int = 2, task: str = "nav", wind: bool = True, **overrides):
    """One drone as a `gymnasium.Env` (no auto-reset). Needs the `gym` extra."""
    from uavjax.envs.gymnasium_env import UAVNavGymEnv

    return UAVNavGymEnv(make(scenario, task, wind, **overrides))


__all__ = [
    "SCENARIOS", "TASKS", "WAYPOINTS", "AutoResetWrapper", "EnvConfig", "State", "UAVNavEnv",
    "make", "make_config", "make_gymnasium", "make_gymnasium_vec", "observation_names",
    "random_rollout", "wrap_for_training",
]
