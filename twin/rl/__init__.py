"""Reinforcement learning on the twin: the MDP, its standard environments, and the DQN."""
