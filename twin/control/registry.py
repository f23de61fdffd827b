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

A user's own controller class needs no registration at all: the spec
``"module:Class"`` (``--policy mymodule:MyController``) imports ``module`` and builds
``Class(cfg, cycle_times)`` (:func:`class_controller`: the constructor contract). Only
the spec string travels to Ray workers, never a registry mutation, with the
``sys.path`` folder the module was found in here (:func:`import_paths`), so that a
worker started before the module was on the path imports it too.

Builders are callables or ``"module:function"`` strings (as Gymnasium registers
environments), imported only when that kind is built, so that naming a kind costs
nothing. A builder is called as ``builder(spec, cfg, cycle_times)``, where
``cycle_times`` is the robot's measured CT(SF) table
(:class:`twin.robot.table.CycleTable`) for controllers that invert it.
"""

from __future__ import annotations

import importlib
import math
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from typing import TYPE_CHECKING

from twin.errors import TwinError

if TYPE_CHECKING:  # importing this module stays cheap: no config, no MuJoCo, no torch
    from twin.config import TwinConfig
    from twin.control.base import Controller

__all__ = ["ControllerKind", "register_controller", "controller_kinds", "make_controller", "is_path",
           "is_class_spec", "class_controller", "import_paths", "add_import_paths", "CheckedController"]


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
        matching = [k for k in _KINDS.values() if k.matches is not None and k.matches(spec)]
        # module:Class is the catch-all: a kind whose own form the spec has (static:fast is a
        # static:SF gone wrong, not a module named static) comes first.
        kind = next((k for k in matching if k.name != "class"), matching[0] if matching else None)
    return kind


def make_controller(spec: str, cfg: "TwinConfig", cycle_times) -> "Controller":
    """The controller that ``spec`` names: a registered kind's name, or a spec a kind matches."""
    kind = _find(spec)
    if kind is None:
        _load_entry_points()
        kind = _find(spec)
    if kind is None:
        named = ", ".join(k for k, v in _KINDS.items() if v.matches is None)
        raise TwinError(f"policy {spec!r} is neither {named}, an existing policy path nor a module:Class")
    return kind.build(spec, cfg, cycle_times)


def _is_tuned(spec: str) -> bool:
    from twin.control.tuned import is_tuned

    return is_tuned(spec)


register_controller("static", "twin.control.controllers:static_controller")
register_controller("feedback", "twin.control.controllers:feedback_controller")
# The tuned feedback by name (the shipped one) or by its folder, before the entry points'
# kinds: the DQN policy kind matches any existing path.
register_controller("feedback-tuned", "twin.control.tuned:tuned_feedback_controller", matches=_is_tuned)


# -- a user's class, by "module:Class" ------------------------------------------------
_CLASS_SPEC = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*:[A-Za-z_][A-Za-z0-9_]*")


def is_class_spec(spec: str) -> bool:
    """A spec ``module.path:ClassName`` that is not an existing path."""
    return bool(_CLASS_SPEC.fullmatch(spec)) and not is_path(spec)


def _import(module: str, spec: str):
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name and (module == exc.name or module.startswith(exc.name + ".")):
            raise TwinError(f"policy {spec!r}: no module named {exc.name!r} on the Python path; put its folder on "
                            "PYTHONPATH (or install it) and try again") from None
        raise TwinError(f"policy {spec!r}: importing {module} fails: {' '.join(str(exc).split())[:160]}") from None
    except Exception as exc:  # noqa: BLE001  (the user's module is theirs to fix, named in one line)
        raise TwinError(f"policy {spec!r}: importing {module} fails: {type(exc).__name__}: "
                        f"{' '.join(str(exc).split())[:160]}") from None


class CheckedController:
    """A user's controller, its every speed factor checked where it enters the line: a
    finite number within ``robot.speed_min .. speed_max``, else a one-line error."""

    def __init__(self, inner, spec: str, lo: float, hi: float) -> None:
        self.inner, self.spec, self.lo, self.hi = inner, spec, lo, hi
        self.name = str(getattr(inner, "name", None) or spec)

    def reset(self) -> None:
        self.inner.reset()

    def __call__(self, observation) -> float:
        sf = self.inner(observation)
        if isinstance(sf, bool) or not isinstance(sf, (int, float)) or not math.isfinite(sf) \
                or not self.lo <= sf <= self.hi:
            raise TwinError(f"policy {self.spec!r} returned the speed factor {sf!r} at t = {observation.t:.1f} s; a "
                            f"controller must return a finite number within {self.lo:g} .. {self.hi:g} "
                            "(robot.speed_min .. robot.speed_max)")
        return float(sf)


def class_controller(spec: str, cfg: "TwinConfig", cycle_times) -> CheckedController:
    """The controller of ``"module:Class"``: ``module`` imported, then ``Class(cfg, cycle_times)``.

    The constructor contract: ``Class(cfg, cycle_times)`` with ``cfg`` the resolved
    :class:`twin.config.TwinConfig` of the run and ``cycle_times`` the robot's measured
    CT(SF) table (:class:`twin.robot.table.CycleTable`:
    ``cycle_times.mean_cycle_time(sf, cfg.robot.cure_s)``, ``speed_for_cycle_time(ct, cure_s)``,
    ``window_edge_sf``); the object keeps :class:`twin.control.base.Controller`'s contract
    (``reset()``, ``__call__(observation) -> SF``; ``name`` optional, default the spec).
    Each SF it returns is checked (:class:`CheckedController`)."""
    module, _, name = spec.partition(":")
    cls = getattr(_import(module, spec), name, None)
    if cls is None or not callable(cls):
        raise TwinError(f"policy {spec!r}: module {module} has no class {name!r}")
    try:
        inner = cls(cfg, cycle_times)
    except TwinError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise TwinError(f"policy {spec!r}: {name}(cfg, cycle_times) fails: {type(exc).__name__}: "
                        f"{' '.join(str(exc).split())[:160]}") from None
    missing = [m for m in ("reset", "__call__") if not callable(getattr(inner, m, None))]
    if missing:
        raise TwinError(f"policy {spec!r}: a {name} has no {' or '.join(missing)}(); a controller needs reset() and "
                        "__call__(observation) -> speed factor")
    return CheckedController(inner, spec, cfg.robot.speed_min, cfg.robot.speed_max)


def import_paths(specs: Sequence[str]) -> tuple[str, ...]:
    """The ``sys.path`` folders that the ``module:Class`` specs' top-level modules are
    imported from here (after importing them), for workers to add (:func:`add_import_paths`)."""
    found: list[str] = []
    _load_entry_points()
    for spec in specs:
        if not is_class_spec(spec) or _find(spec) is not _KINDS.get("class"):
            continue
        top = spec.partition(":")[0].split(".")[0]
        module = sys.modules.get(top) or _import(top, spec)
        origin = getattr(module, "__file__", None)
        if not origin:
            continue
        here = Path(origin).resolve().parent
        if Path(origin).name == "__init__.py":
            here = here.parent
        folder = str(here)
        if folder not in found:
            found.append(folder)
    return tuple(found)


def add_import_paths(paths: Sequence[str]) -> None:
    """Put ``paths`` (:func:`import_paths`) at the end of ``sys.path`` where missing."""
    for folder in paths:
        if folder not in sys.path:
            sys.path.append(folder)


register_controller("class", class_controller, matches=is_class_spec)
