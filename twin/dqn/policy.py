"""Trained policies as controllers: load ``policy.pt`` safely and act greedily.

A policy directory (``policies/<name>/`` or a ``twin train`` run directory)
holds ``policy.pt`` (network weights, the normaliser's bounds, the action step)
and ``config.toml``. Loading checks that the file is a twin DQN policy whose
checksum matches its contents (:mod:`twin.dqn.checkpoint`) and whose observation
layout and network shape match this twin; anything else is a one-line
:class:`TwinError`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from twin.config import TwinConfig
from twin.errors import TwinError
from twin.control.base import Observation
from twin.dqn.checkpoint import POLICY_FILE, POLICY_KIND, load_checked
from twin.env.mdp import HOLD, N_ACTIONS, OBS_NAMES, observation_vector
from twin.dqn.network import QNetwork
from twin.dqn.normalize import MinMaxNormalizer

__all__ = ["PolicyController", "load_policy_controller", "policy_controller"]


class PolicyController:
    """Greedy DQN policy: Observation -> speed factor (last SF +- one step)."""

    def __init__(self, net: QNetwork, norm: MinMaxNormalizer, speed_step: float,
                 speed_min: float, speed_max: float, name: str) -> None:
        self.net, self.norm, self.step = net, norm, speed_step
        self.lo, self.hi = speed_min, speed_max
        self.name = name

    def reset(self) -> None:
        pass

    def action(self, obs: Observation) -> int:
        x = torch.from_numpy(self.norm(observation_vector(obs)))
        with torch.no_grad():
            return int(self.net(x).argmax())

    def __call__(self, obs: Observation) -> float:
        sf = obs.sf + (self.action(obs) - HOLD) * self.step
        return min(max(sf, self.lo), self.hi)


def load_policy_controller(path: Path, cfg: TwinConfig) -> PolicyController:
    """The policy at ``path`` (a directory holding policy.pt, or the file itself)."""
    path = Path(path)
    file = path / POLICY_FILE if path.is_dir() else path
    if path.is_dir() and not file.is_file():
        raise TwinError(f"policy directory {path} has no {POLICY_FILE}; train one with `twin train --out {path}`")
    obj = load_checked(file, POLICY_KIND, "policy")
    if list(obj.get("obs_names", [])) != list(OBS_NAMES) or obj.get("n_actions") != N_ACTIONS:
        raise TwinError(f"policy {file} was trained on another observation or action layout "
                        f"(expected {len(OBS_NAMES)} observations {', '.join(OBS_NAMES)} and {N_ACTIONS} actions)")
    hidden = tuple(int(h) for h in obj["hidden"])
    net = QNetwork(len(OBS_NAMES), hidden, N_ACTIONS).double()
    try:
        net.load_state_dict(obj["state_dict"])
    except (RuntimeError, KeyError) as exc:
        detail = " ".join(str(exc).split())[:160]
        raise TwinError(f"policy {file} does not match its declared network {list(hidden)}: {detail}") from None
    net.eval()
    norm = MinMaxNormalizer(len(OBS_NAMES))
    norm.load({"low": obj["norm_low"].numpy(), "high": obj["norm_high"].numpy()})
    if not (np.all(np.isfinite(norm.low)) and np.all(np.isfinite(norm.high))):
        raise TwinError(f"policy {file} has no normaliser bounds; it was saved before any training step")
    return PolicyController(net, norm, float(obj["speed_step"]), cfg.robot.speed_min, cfg.robot.speed_max,
                            name=str(path))


def policy_controller(spec: str, cfg: TwinConfig, cycle_times=None) -> PolicyController:
    """The controller registry's builder for the ``policy`` kind (:mod:`twin.control.registry`):
    ``spec`` is the path of a policy directory or file; ``cycle_times`` is not needed."""
    return load_policy_controller(Path(spec), cfg)
