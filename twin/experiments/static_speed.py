"""The ``static:SF`` controller kind: the robot at a fixed speed factor, ``static:1.1``.

``static`` alone is the paper's benchmark (SF 1); ``static:SF`` holds any SF of the
controller's range (``robot.speed_min`` .. ``robot.speed_max``, within the cell's
physical 0.5 .. 3.0). The kind is declared to the controller registry as the
``twin.controllers`` entry point ``static-speed`` (``pyproject.toml``), so that every
command that takes ``--policy`` takes it, and the control package stays as it is.
"""

from __future__ import annotations

import re

from twin.control.controllers import StaticController
from twin.control.registry import ControllerKind
from twin.errors import TwinError

__all__ = ["PREFIX", "parse_static_speed", "static_speed_controller", "STATIC_SPEED_KIND", "is_static_speed"]

PREFIX = "static:"
_DECIMAL = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)")


def is_static_speed(spec: str) -> bool:
    """A spec of this kind: ``static:`` and something."""
    return spec.startswith(PREFIX)


def parse_static_speed(spec: str, cfg=None) -> float:
    """The SF of ``static:SF``, once it is a plain decimal within the cell's physical range and,
    with ``cfg``, within the config's controller range; else a one-line :class:`TwinError`."""
    from twin.motion.params import CELL_SF_MAX, CELL_SF_MIN

    text = spec[len(PREFIX):].strip()
    if not _DECIMAL.fullmatch(text):
        raise TwinError(f"policy {spec!r}: static:SF takes a speed factor such as static:1.1, got {text!r}")
    sf = float(text)
    if not CELL_SF_MIN <= sf <= CELL_SF_MAX:
        raise TwinError(f"policy {spec!r}: SF {sf:g} is outside the cell's physical range {CELL_SF_MIN:g} .. "
                        f"{CELL_SF_MAX:g}")
    if cfg is not None:
        lo, hi = cfg.robot.speed_min, cfg.robot.speed_max
        if sf > hi:
            raise TwinError(f"policy {spec!r}: SF {sf:g} is above robot.speed_max {hi:g}, the fastest a controller may "
                            f"choose; raise robot.speed_max (in the config, or --set robot.speed_max={sf:g} in a "
                            "what-if) or choose a lower SF")
        if sf < lo:
            raise TwinError(f"policy {spec!r}: SF {sf:g} is below robot.speed_min {lo:g}, the slowest a controller may "
                            "choose; lower robot.speed_min or choose a higher SF")
    return sf


def static_speed_controller(spec: str, cfg, cycle_times=None) -> StaticController:
    """The registry's builder for ``static:SF``."""
    controller = StaticController(parse_static_speed(spec, cfg))
    controller.name = spec
    return controller


STATIC_SPEED_KIND = ControllerKind("static:SF", static_speed_controller, matches=is_static_speed)
"""The ``static:SF`` kind, declared as the ``twin.controllers`` entry point ``static-speed``."""
