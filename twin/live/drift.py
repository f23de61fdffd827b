"""Online change detection on cycle times: a two-sided CUSUM on the relative residual
against the twin's prediction (Page 1954; Montgomery, *Introduction to Statistical Quality
Control*, ch. 9, the tabular CUSUM).

Each cycle time ``ct`` [s] is compared with the twin's reference ``ref`` [s]: ``x = ct / ref - 1``.
The upper and lower sums ``S+ = max(0, S+ + x - k)``, ``S- = max(0, S- - x - k)`` alarm when one
passes ``h``. The change began at the cycle after the sum last left zero; its size is the mean
residual since then (times ``ref``, in seconds). After an alarm the reference moves to the new
level, so that a second change is seen as its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from twin.errors import TwinError

__all__ = ["Cusum", "DriftAlert", "DEFAULT_K", "DEFAULT_H"]

DEFAULT_K = 0.025
"""The CUSUM's slack k, relative: half the smallest change worth an alarm, a 5% shift of the
mean cycle time [A]."""
DEFAULT_H = 0.25
"""The decision interval h, relative: with a cycle-to-cycle spread of about 5% [A], a 5% shift
alarms after about 10 cycles and an unchanged mean seldom (Montgomery's h = 5 sigma)."""


@dataclass(frozen=True)
class DriftAlert:
    """A detected change of one station's cycle time."""

    station: str
    """"robot" or "operator"."""
    direction: str
    """"slower" or "faster"."""
    size_s: float
    """The change of the mean cycle time [s] (positive: slower)."""
    relative: float
    """The change relative to the reference (0.1: 10% slower)."""
    reference_s: float
    """The twin's reference cycle time before the change [s]."""
    began_at: float
    """The plant's timestamp of the first changed cycle's end [s since the epoch]."""
    began_cycle: int
    """The station's cycle number (from 0) where the change began."""
    detected_at: float
    """The plant's timestamp when the alarm rose [s since the epoch]."""

    def line(self) -> str:
        """The alert as one line, with the proposed recalibration."""
        from datetime import datetime, timezone

        began = datetime.fromtimestamp(self.began_at, timezone.utc).isoformat(timespec="seconds")
        fix = ("recalibrate the robot: `twin calibrate --log <this session's --log>`" if self.station == "robot"
               else f"recalibrate the operator: base_ct_s about {self.reference_s + self.size_s:.1f} s "
                    "(`twin calibrate --log <this session's --log>`)")
        return (f"drift: {self.station} cycle time {self.direction} by {abs(self.size_s):.2f} s "
                f"({self.relative:+.1%} of {self.reference_s:.2f} s) since {began} (cycle {self.began_cycle}); {fix}")


class Cusum:
    """The two-sided tabular CUSUM of one station (see the module).

    Args:
        station: the station's name, for the alert.
        k: slack, relative (> 0).
        h: decision interval, relative (> 0).
    """

    def __init__(self, station: str, k: float = DEFAULT_K, h: float = DEFAULT_H) -> None:
        for name, v in (("k", k), ("h", h)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and 0.0 < v <= 10.0):
                raise TwinError(f"the CUSUM's {name} = {v!r} must be a number in (0, 10]")
        self.station, self.k, self.h = station, float(k), float(h)
        self.shift = 0.0
        """The relative level the reference has moved to after earlier alarms."""
        self.n = 0
        self._hi = self._lo = 0.0
        self._hi_start = self._lo_start = 0
        self._xs: list[tuple[float, float]] = []  # (x, t) since the last alarm
        self.alerts: list[DriftAlert] = []

    def update(self, ct: float, ref: float, t: float) -> DriftAlert | None:
        """Take one cycle time ``ct`` [s] against the twin's reference ``ref`` [s], the cycle ended at
        the plant's ``t`` [s]; a :class:`DriftAlert` when the sum passes ``h``, else None."""
        if not (math.isfinite(ct) and math.isfinite(ref) and ref > 0 and ct >= 0):
            return None
        x = ct / ref - 1.0 - self.shift
        i = len(self._xs)
        self._xs.append((x, t))
        self.n += 1
        if self._hi == 0.0:
            self._hi_start = i
        if self._lo == 0.0:
            self._lo_start = i
        self._hi = max(0.0, self._hi + x - self.k)
        self._lo = max(0.0, self._lo - x - self.k)
        if self._hi == 0.0:
            self._hi_start = i + 1
        if self._lo == 0.0:
            self._lo_start = i + 1
        for s, start, direction in ((self._hi, self._hi_start, "slower"), (self._lo, self._lo_start, "faster")):
            if s > self.h:
                since = self._xs[start:]
                rel = sum(v for v, _ in since) / len(since)
                base = ref * (1.0 + self.shift)
                alert = DriftAlert(self.station, direction, rel * ref, rel / (1.0 + self.shift), base,
                                   since[0][1], self.n - len(since), t)
                self.alerts.append(alert)
                self.shift += rel
                self._hi = self._lo = 0.0
                self._xs.clear()
                return alert
        if len(self._xs) > 100_000:  # bound the memory of a long session: keep the open run
            keep = min(self._hi_start, self._lo_start)
            self._xs = self._xs[keep:]
            self._hi_start -= keep
            self._lo_start -= keep
        return None
