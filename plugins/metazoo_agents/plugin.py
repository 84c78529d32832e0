"""Registers the PPO and SAC agents."""

from metazoo import hookimpl
from metazoo_agents.agent import PPOAgent, SACAgent


@hookimpl
def register_agents(register):
    register(PPOAgent)
    register(SACAgent)
