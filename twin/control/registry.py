"""Controllers by name: a registry of kinds, so that new controllers plug in without editing this package.

A *kind* has a name, a builder and, optionally, a test that recognises specs
of that kind that are not its name (a trained policy is given by its path).
:func:`make_controller` turns a spec — ``"static"``, ``"feedback"``, a policy
directory, or any registered name — into a controller
(:class:`twin.control.base.Controller`).

Builders are given as ``"module:function"`` entry points (as Gymnasium
registers environments), imported only when that kind is built, so that
naming a kind costs nothing; ``twin/__init__.py`` registers the DQN policy
kind there, and a user registers their own with :func:`register_controller`.
A builder is called as ``builder(spec, cfg, cycle_times)``, where
``cycle_times`` is the robot's measured CT(SF) table
(:class:`twin.robot.table.CycleTable`) for controllers that invert it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from typing import TYPE_CHECKING

from twin.errors import TwinError

if TYPE_CHECKING:  # importing this module stays cheap: no config, no MuJoCo, no torch
    from twin.config import TwinConfig
    from twin.control.base import Controller

__all__ = ["ControllerKind", "register_controller", "controller_kinds", "make_controller", "is_path"]


@dataclass(frozen=True)
class ControllerKind:
    """One kind of controller: ``name``, a builder (callable or ``"module:function"``)
    and ``matches(spec) -> bool`` for specs other than the name (None: the name only)."""

    name: str
    builder: Callable | str
    matches: Callable[[str], bool] | None = None

    def build(self, spec: str, cfg: "TwinConfig", cycle_times) -> "Controller":
        builder = self.builder
        if isinstance(builder, str):
            module, _, function = builder.partition(":")
            builder = getattr(importlib.import_module(module), function)
        return builder(spec, cfg, cycle_times)


_KINDS: dict[str, ControllerKind] = {}


def register_controller(name: str, builder: Callable | str, matches: Callable[[str], bool] | None = None) -> None:
    """Register (or replace) the controller kind ``name``."""
    _KINDS[name] = ControllerKind(name, builder, matches)


def controller_kinds() -> tuple[str, ...]:
    """The registered kinds' names, in registration order."""
    return tuple(_KINDS)


def is_path(spec: str) -> bool:
    """A spec that names an existing file or folder (a trained policy)."""
    return Path(spec).exists()


def make_controller(spec: str, cfg: "TwinConfig", cycle_times) -> "Controller":
    """The controller that ``spec`` names: a registered kind's name, or a spec a kind matches."""
    kind = _KINDS.get(spec)
    if kind is None:
        kind = next((k for k in _KINDS.values() if k.matches is not None and k.matches(spec)), None)
    if kind is None:
        named = ", ".join(k for k, v in _KINDS.items() if v.matches is None)
        raise TwinError(f"policy {spec!r} is neither {named} nor an existing policy path")
    return kind.build(spec, cfg, cycle_times)


register_controller("static", "twin.control.controllers:static_controller")
register_controller("feedback", "twin.control.controllers:feedback_controller")
