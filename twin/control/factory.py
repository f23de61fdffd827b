"""Controllers by name: "static", "feedback", or the path of a trained policy."""

from __future__ import annotations

from pathlib import Path

from twin.config import TwinConfig
from twin.control.controllers import FeedbackController, StaticController
from twin.errors import TwinError

__all__ = ["make_controller"]


def make_controller(name: str, cfg: TwinConfig, backend):
    """The controller called ``name``; a path loads a trained DQN policy."""
    if name == "static":
        return StaticController(1.0)
    if name == "feedback":
        return FeedbackController(cfg, backend.table)
    if not Path(name).exists():
        raise TwinError(f"policy {name!r} is neither static, feedback nor an existing policy path")
    from twin.rl.policy import load_policy_controller

    return load_policy_controller(Path(name), cfg)
