"""The learners of SPEC section 5: TD3, SAC and DDPG with LSTM or MLP actors."""

from uavjax.agents.config import ALGOS, NETS, TrainConfig
from uavjax.agents.learner import Agent, AgentOptState, AgentParams, make_agent

__all__ = ["ALGOS", "NETS", "Agent", "AgentOptState", "AgentParams", "TrainConfig",
           "make_agent"]
