"""The learners: TD3, SAC and DDPG with LSTM or MLP actors (docs/design.md, "Learners")."""

from uavjax.agents.config import APPROACHES, TrainConfig, approach_config
from uavjax.agents.learner import Agent, AgentOptState, AgentParams, make_agent

__all__ = ["APPROACHES", "Agent", "AgentOptState", "AgentParams", "TrainConfig",
           "approach_config", "make_agent"]
