"""Controllers by name: a registry of kinds, so that new controllers plug in without editing this package.

A *kind* has a name, a builder and, optionally, a test that recognises specs
of that kind that are not its name (a trained policy is given by its path).
:func:`make_controller` turns a spec — ``"static"``, ``"feedback"``, a policy
directory, or any registered name — into a controller
(:class:`twin.control.base.Controller`).

Every kind is registered here, in one place: the built-ins below (``static``,
``feedback``, ``feedback-tuned`` and its folders), then the kinds that installed
packages declare in the ``twin.controllers`` entry-point group, loaded the first time
a spec is not a built-in's. The twin's own trained DQN policies are such a kind
(``policy``, declared in ``pyproject.toml``: it matches any existing path), so the
control layer never imports the learner. A user adds a kind with
:func:`register_controller` or with an entry point of their own package, whose
object is a :class:`ControllerKind`.

Builders are callables or ``"module:function"`` strings (as Gymnasium registers
environments), imported only when that kind is built, so that naming a kind costs
nothing. A builder is called as ``builder(spec, cfg, cycle_times)``, where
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
ENTRY_POINT_GROUP = "twin.controllers"
"""The entry-point group in which installed packages declare controller kinds."""
_LOADED: list[bool] = []


def register_controller(name: str, builder: Callable | str, matches: Callable[[str], bool] | None = None) -> None:
    """Register (or replace) the controller kind ``name``."""
    _KINDS[name] = ControllerKind(name, builder, matches)


def controller_kinds() -> tuple[str, ...]:
    """The registered kinds' names, in registration order (the built-ins, then the entry points')."""
    _load_entry_points()
    return tuple(_KINDS)


def is_path(spec: str) -> bool:
    """A spec that names an existing file or folder (a trained policy)."""
    return Path(spec).exists()


def _load_entry_points() -> None:
    """Register the kinds of the ``twin.controllers`` entry points, once per process."""
    if _LOADED:
        return
    _LOADED.append(True)
    from importlib.metadata import entry_points

    for point in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda p: p.name):
        if point.name in _KINDS:
            continue
        try:
            kind = point.load()
        except Exception as exc:  # noqa: BLE001  (a broken plugin is the user's to fix, named in one line)
            raise TwinError(f"the controller kind {point.name!r} ({point.value}, entry point group "
                            f"{ENTRY_POINT_GROUP}) does not load: {' '.join(str(exc).split())[:160]}") from None
        if not isinstance(kind, ControllerKind):
            raise TwinError(f"the entry point {point.name} = {point.value!r} in group {ENTRY_POINT_GROUP} must name "
                            f"a twin.control.registry.ControllerKind, got a {type(kind).__name__}")
        _KINDS[kind.name] = kind


def _find(spec: str) -> ControllerKind | None:
    kind = _KINDS.get(spec)
    if kind is None:
        kind = next((k for k in _KINDS.values() if k.matches is not None and k.matches(spec)), None)
    return kind


def make_controller(spec: str, cfg: "TwinConfig", cycle_times) -> "Controller":
    """The controller that ``spec`` names: a registered kind's name, or a spec a kind matches."""
    kind = _find(spec)
    if kind is None:
        _load_entry_points()
        kind = _find(spec)
    if kind is None:
        named = ", ".join(k for k, v in _KINDS.items() if v.matches is None)
        raise TwinError(f"policy {spec!r} is neither {named} nor an existing policy path")
    return kind.build(spec, cfg, cycle_times)


def _is_tuned(spec: str) -> bool:
    from twin.control.tuned import is_tuned

    return is_tuned(spec)


register_controller("static", "twin.control.controllers:static_controller")
register_controller("feedback", "twin.control.controllers:feedback_controller")
# The tuned feedback by name (the shipped one) or by its folder, before the entry points'
# kinds: the DQN policy kind matches any existing path.
register_controller("feedback-tuned", "twin.control.tuned:tuned_feedback_controller", matches=_is_tuned)
