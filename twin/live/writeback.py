"""The SF write-back's rules, apart from any link: bounds, rate limits, acknowledgement, fallback.

A controller's wish goes through :meth:`Governor.propose`: clipped to ``[sf_min, sf_max]`` (inside
the cell's physical range, :mod:`twin.live.mapping`), moved at most ``max_step`` towards it, and
refused while ``max_changes_per_min`` writes already lie in the last 60 s. A write not
acknowledged (the plant echoing the value) within ``ack_timeout_s`` turns the governor to
**fallback**: the fallback SF is written and nothing else until :meth:`Governor.resume`. The
clock is passed in (seconds, monotonic), so the rules are tested without waiting.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from twin.errors import TwinError
from twin.live.mapping import WriteBack

__all__ = ["Governor", "Write"]


@dataclass(frozen=True)
class Write:
    """One value to write: the SF, why, and what was asked for."""

    sf: float
    reason: str
    requested: float | None = None


class Governor:
    """The write-back's state (see the module)."""

    def __init__(self, cfg: WriteBack) -> None:
        self.cfg = cfg
        self.current: float | None = None
        """The last SF written."""
        self._times: deque = deque()
        self.pending: tuple[float, float] | None = None
        """(SF, when written) of a write not yet acknowledged."""
        self.fallback = False
        self.reason = ""

    def propose(self, sf: float, now: float, plant_sf: float | None = None) -> Write | None:
        """The write that a controller's ``sf`` leads to at ``now`` [s], or None (no change, rate limit,
        fallback). The first write steps from ``plant_sf`` (the SF the plant reports, when it is inside the
        bounds), else from the fallback. A non-finite ``sf`` is an error: a controller's bug is never written."""
        if isinstance(sf, bool) or not isinstance(sf, (int, float)) or not math.isfinite(sf):
            raise TwinError(f"the controller proposed SF {sf!r}, not a finite number; nothing written")
        if self.fallback:
            return None
        c = self.cfg
        target = min(max(float(sf), c.sf_min), c.sf_max)
        start = plant_sf if (isinstance(plant_sf, float) and math.isfinite(plant_sf)
                             and c.sf_min <= plant_sf <= c.sf_max) else c.fallback_sf
        base = self.current if self.current is not None else start
        step = min(max(target - base, -c.max_step), c.max_step)
        value = round(base + step, 6)
        if self.current is not None and abs(value - self.current) < 1e-9:
            return None
        while self._times and now - self._times[0] >= 60.0:
            self._times.popleft()
        if len(self._times) >= c.max_changes_per_min:
            return None
        reason = "controller"
        if target != sf:
            reason += f" (clipped to [{c.sf_min:g}, {c.sf_max:g}])"
        if value != round(target, 6):
            reason += f" (step limited to {c.max_step:g})"
        return Write(value, reason, float(sf))

    def written(self, w: Write, now: float) -> None:
        """Book that ``w`` was written at ``now`` [s]."""
        self.current = w.sf
        if not w.reason.startswith("fallback"):
            self._times.append(now)
        self.pending = (w.sf, now)

    def acked(self, sf: float, now: float) -> float | None:
        """The plant echoed ``sf`` at ``now`` [s]: the round trip [s] of the write it answers, or None."""
        if self.pending is not None and abs(sf - self.pending[0]) < 1e-6:
            rtt = now - self.pending[1]
            self.pending = None
            return rtt
        return None

    def check(self, now: float) -> Write | None:
        """The fallback write when the last write went unacknowledged past ``ack_timeout_s``, else None."""
        if self.pending is not None and now - self.pending[1] > self.cfg.ack_timeout_s and not self.fallback:
            return self.to_fallback(f"fallback: no acknowledgement within {self.cfg.ack_timeout_s:g} s")
        return None

    def to_fallback(self, reason: str) -> Write:
        """Turn to fallback for ``reason``; the write of the fallback SF."""
        self.fallback, self.reason = True, reason
        return Write(self.cfg.fallback_sf, reason if reason.startswith("fallback") else f"fallback: {reason}")

    def resume(self) -> None:
        """Leave fallback (the link is back and acknowledging)."""
        self.fallback, self.reason, self.pending = False, "", None
