"""Trained policies as controllers: load ``policy.pt`` safely and act greedily.

A policy directory (``policies/<name>/`` or a ``twin train`` run directory)
holds ``policy.pt`` (network weights, the normaliser's bounds, the action step)
and ``config.toml``. Loading checks that the file is a twin DQN policy whose
checksum matches its contents (:mod:`twin.dqn.checkpoint`), whose observation
layout and network shape match this twin and whose every field has its type,
dtype, shape and range (:class:`twin.dqn.checkpoint.Fields`); anything else is
a one-line :class:`TwinError` naming the file and the field.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch

from twin.config import DQNConfig, RLConfig, TwinConfig
from twin.errors import TwinError
from twin.control.base import Observation
from twin.dqn.checkpoint import POLICY_FILE, POLICY_KIND, Fields, load_checked
from twin.env.mdp import HOLD, N_ACTIONS, OBS_NAMES, observation_vector
from twin.dqn.network import QNetwork
from twin.dqn.normalize import MinMaxNormalizer

__all__ = ["PolicyController", "load_policy_controller", "policy_controller", "network_shapes", "check_hidden",
           "check_norm_bounds"]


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


def network_shapes(hidden: tuple[int, ...]) -> dict[str, tuple[int, ...]]:
    """The ``state_dict`` shapes of a :class:`QNetwork` with ``hidden`` layers on this twin's observations."""
    shapes, width = {}, len(OBS_NAMES)
    for i, h in enumerate((*hidden, N_ACTIONS)):
        shapes[f"net.{2 * i}.weight"], shapes[f"net.{2 * i}.bias"] = (h, width), (h,)
        width = h
    return shapes


def _bounds(cls: type, name: str) -> dict:
    return next(f.metadata for f in dataclasses.fields(cls) if f.name == name)


def check_hidden(fields: Fields, value: object, name: str = "hidden") -> tuple[int, ...]:
    """Hidden layer sizes within the config's bounds (``dqn.hidden``)."""
    meta = _bounds(DQNConfig, "hidden")
    sizes = fields.list(value, name)
    return tuple(fields.integer(h, f"{name}[{i}]", int(meta["gt"]) + 1, int(meta["max"])) for i, h in enumerate(sizes))


def check_norm_bounds(fields: Fields, low: object, high: object, low_name: str, high_name: str) -> None:
    """Normaliser bounds: finite float64 (n_obs,) tensors, low <= high (equal bounds map to 0,
    see :class:`MinMaxNormalizer`)."""
    shape = (len(OBS_NAMES),)
    fields.tensor(low, low_name, torch.float64, shape)
    fields.tensor(high, high_name, torch.float64, shape)
    above = [OBS_NAMES[i] for i in torch.nonzero(low > high).flatten().tolist()]
    fields.check(not above, low_name, f"must not exceed {high_name}, but does for {', '.join(above[:3])}")


def load_policy_controller(path: Path, cfg: TwinConfig) -> PolicyController:
    """The policy at ``path`` (a directory holding policy.pt, or the file itself).

    Every field is checked (:class:`Fields`): the layout, the network's sizes and
    weights (float64, finite, the declared shapes), the normaliser's bounds and the
    action step (the config's bounds of ``rl.speed_step``)."""
    path = Path(path)
    file = path / POLICY_FILE if path.is_dir() else path
    if path.is_dir() and not file.is_file():
        raise TwinError(f"policy directory {path} has no {POLICY_FILE}; train one with `twin train --out {path}`")
    obj = load_checked(file, POLICY_KIND, "policy")
    f = Fields("policy", file, "retrain it")
    names, n_actions = f.get(obj, "obs_names"), f.get(obj, "n_actions")
    if not isinstance(names, (list, tuple)) or list(names) != list(OBS_NAMES) or \
            isinstance(n_actions, bool) or n_actions != N_ACTIONS:
        raise TwinError(f"policy {file} was trained on another observation or action layout "
                        f"(expected {len(OBS_NAMES)} observations {', '.join(OBS_NAMES)} and {N_ACTIONS} actions)")
    hidden = check_hidden(f, f.get(obj, "hidden"))
    shapes = network_shapes(hidden)
    sd = f.dict(f.get(obj, "state_dict"), "state_dict")
    got = {k: list(v.shape) if isinstance(v, torch.Tensor) else None for k, v in sd.items()}
    if got != {k: list(v) for k, v in shapes.items()}:
        differ = [f"{k} is {got[k]}, expected {list(shapes[k])}" for k in shapes
                  if k in got and got[k] != list(shapes[k])]
        differ += [f"{k} missing" for k in shapes if k not in got] + [f"{k} unexpected" for k in got if k not in shapes]
        f.fail("state_dict", f"does not match its declared network {list(hidden)} ({', '.join(differ[:3])})")
    f.state_dict(sd, "state_dict", shapes)
    low, high = f.get(obj, "norm_low"), f.get(obj, "norm_high")
    if isinstance(low, torch.Tensor) and isinstance(high, torch.Tensor) and low.dtype == high.dtype == torch.float64 \
            and bool(torch.isinf(low).all()) and bool(torch.isinf(high).all()):
        raise TwinError(f"policy {file} has no normaliser bounds; it was saved before any training step")
    check_norm_bounds(f, low, high, "norm_low", "norm_high")
    step_meta = _bounds(RLConfig, "speed_step")
    speed_step = f.number(f.get(obj, "speed_step"), "speed_step", step_meta["gt"], step_meta["max"], lo_open=True)
    f.string(f.get(obj, "config_toml"), "config_toml")
    net = QNetwork(len(OBS_NAMES), hidden, N_ACTIONS).double()
    net.load_state_dict(sd)  # keys, dtypes and shapes checked above
    net.eval()
    norm = MinMaxNormalizer(len(OBS_NAMES))
    norm.load({"low": low.numpy(), "high": high.numpy()})
    return PolicyController(net, norm, speed_step, cfg.robot.speed_min, cfg.robot.speed_max, name=str(path))


def policy_controller(spec: str, cfg: TwinConfig, cycle_times=None) -> PolicyController:
    """The controller registry's builder for the ``policy`` kind (:mod:`twin.control.registry`):
    ``spec`` is the path of a policy directory or file; ``cycle_times`` is not needed."""
    return load_policy_controller(Path(spec), cfg)
