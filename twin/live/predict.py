"""The next 30 minutes: the buffer's level and when the operator starves or the robot blocks.

The line's own rule (:mod:`twin.line.sim`) run forward from the shadow's state with the mean
cycle times it has seen: the robot finishes a product every ``robot_ct`` [s] into a free slot
(blocked, product in the cup, while the buffer is full); the operator takes the oldest product
as soon as they are free and finishes it ``operator_ct`` [s] later (starved while the buffer is
empty). Deterministic: the forecast of the means, not of the spread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from twin.errors import TwinError

__all__ = ["Forecast", "forecast", "HORIZON_S"]

HORIZON_S = 1800.0
"""The forecast's horizon: 30 minutes [s]."""


@dataclass(frozen=True)
class Forecast:
    """What the line will do over the horizon, from ``t0`` (the plant's time) [s]."""

    t0: float
    levels: tuple[tuple[float, int], ...]
    """(seconds after t0, buffer level) after every change, the first at 0."""
    starve_at_s: float | None
    """Seconds after t0 when the operator is first starved (free with an empty buffer); None: not within the horizon."""
    block_at_s: float | None
    """Seconds after t0 when the robot is first blocked (a product ready, the buffer full); None: not within."""
    level_end: int
    """The buffer's level at the horizon."""

    def line(self) -> str:
        """One line: the level at the horizon and the first starve and block."""
        def when(s):
            return "not within 30 min" if s is None else f"in {s / 60.0:.1f} min"
        return (f"forecast 30 min: buffer {self.levels[0][1]} -> {self.level_end}; operator starves "
                f"{when(self.starve_at_s)}; robot blocks {when(self.block_at_s)}")


def _check(name: str, v: float, lo: float = 0.0) -> float:
    if not (isinstance(v, (int, float)) and math.isfinite(v) and v > lo):
        raise TwinError(f"the forecast's {name} = {v!r} must be a finite number above {lo}")
    return float(v)


def forecast(t0: float, level: int, capacity: int, robot_ct: float, operator_ct: float,
             robot_started: float | None = None, operator_started: float | None = None,
             horizon_s: float = HORIZON_S) -> Forecast:
    """Run the line's rule from ``t0`` [s] (see the module).

    Args:
        t0: the plant's time now [s].
        level: products in the buffer now (0 .. ``capacity``).
        capacity: the buffer's slots (>= 1).
        robot_ct: the robot's mean cycle time [s] (> 0).
        operator_ct: the operator's mean cycle time [s] (> 0).
        robot_started: the start [s] of the robot's cycle in progress; None: it starts at ``t0``.
        operator_started: the start [s] of the operator's cycle in progress; None: free at ``t0``.
        horizon_s: how far ahead [s].
    """
    robot_ct, operator_ct, horizon_s = _check("robot_ct", robot_ct), _check("operator_ct", operator_ct), \
        _check("horizon_s", horizon_s)
    if not (isinstance(capacity, int) and capacity >= 1 and isinstance(level, int) and 0 <= level <= capacity):
        raise TwinError(f"the forecast's buffer level {level!r} must be an integer in 0 .. {capacity!r}")
    r_done = (robot_started if robot_started is not None else t0) + robot_ct - t0
    r_done = max(r_done, 0.0)
    o_done = max((operator_started + operator_ct - t0) if operator_started is not None else 0.0, 0.0)
    o_busy = operator_started is not None
    levels, starve, block = [(0.0, level)], None, None
    r_blocked = False
    if not o_busy:
        if level > 0:
            level -= 1
            o_busy, o_done = True, operator_ct
            levels.append((0.0, level))
        else:
            starve = 0.0
    while True:
        t_r = math.inf if r_blocked else r_done
        t_o = o_done if o_busy else math.inf
        t = min(t_r, t_o)
        if t > horizon_s:
            break
        if t_o <= t_r:  # the operator finishes a product
            o_busy = False
            if level > 0:
                level -= 1
                o_busy, o_done = True, t + operator_ct
                levels.append((t, level))
                if r_blocked:  # the slot it freed takes the blocked robot's product at once
                    level += 1
                    r_blocked, r_done = False, t + robot_ct
                    levels.append((t, level))
            elif starve is None:
                starve = t
        else:  # the robot's product is ready
            if level < capacity:
                level += 1
                r_done = t + robot_ct
                levels.append((t, level))
                if not o_busy:  # a starved operator takes it at once
                    level -= 1
                    o_busy, o_done = True, t + operator_ct
                    levels.append((t, level))
            else:
                r_blocked = True
                if block is None:
                    block = t
    return Forecast(t0, tuple(levels), starve, block, level)
