"""The Q-network: a small MLP with ReLU (paper: one hidden layer of 5 nodes)."""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["QNetwork"]


class QNetwork(nn.Module):
    """Maps normalised observations (B, obs_dim) to action values (B, n_actions)."""

    def __init__(self, obs_dim: int, hidden: tuple[int, ...], n_actions: int) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        width = obs_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU()]
            width = h
        layers.append(nn.Linear(width, n_actions))
        self.net = nn.Sequential(*layers)
        self.obs_dim, self.hidden, self.n_actions = obs_dim, tuple(hidden), n_actions

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(x)
