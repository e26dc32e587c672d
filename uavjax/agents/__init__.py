"""The learners: TD3, SAC and DDPG with LSTM or MLP actors (docs/design.md, "Learners")."""

from uavjax.agents.config import ALGOS, APPROACHES, NETS, TrainConfig, approach_config, approach_of
from uavjax.agents.learner import Agent, AgentOptState, AgentParams, make_agent

__all__ = ["ALGOS", "APPROACHES", "NETS", "Agent", "AgentOptState", "AgentParams",
           "TrainConfig", "approach_config", "approach_of", "make_agent"]
