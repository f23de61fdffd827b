"""Controllers that choose the robot's speed factor at each robot-cycle start.

* ``static``: SF = 1 always, the paper's benchmark.
* ``feedback``: what a practitioner would try before RL. It keeps a running
  estimate of the human's cycle time (exponential filter of the observed CCT)
  and aims the robot's cycle time at it, corrected by the buffer level:

      CT_aim = CCT_est x (1 + k (BC - BC_target))

  (a fuller buffer slows the robot, an emptier one speeds it up), then inverts
  the robot's measured CT(SF) curve (the calibrated table, swept from the
  physics) to get SF, clipped to the config's bounds. A learned policy is the
  third kind (``twin.rl``).
"""

from __future__ import annotations

from twin.config import TwinConfig
from twin.line.sim import Observation
from twin.robot.table import CycleTable

__all__ = ["StaticController", "FeedbackController", "CONTROLLERS"]

CONTROLLERS = ("static", "feedback")


class StaticController:
    """Fixed speed factor (default 1.0)."""

    name = "static"

    def __init__(self, speed: float = 1.0) -> None:
        self.speed = speed

    def reset(self) -> None:
        pass

    def __call__(self, obs: Observation) -> float:
        return self.speed


class FeedbackController:
    """Buffer-level and collaborator-CT feedback (see the module docstring)."""

    name = "feedback"

    def __init__(self, cfg: TwinConfig, table: CycleTable) -> None:
        self._fb = cfg.feedback
        self._lo, self._hi = cfg.robot.speed_min, cfg.robot.speed_max
        self._cure = cfg.robot.cure_s
        self._table = table
        self.reset()

    def reset(self) -> None:
        self._cct: float | None = None

    def __call__(self, obs: Observation) -> float:
        a = self._fb.ct_filter
        self._cct = obs.cct if self._cct is None else (1 - a) * self._cct + a * obs.cct
        aim = self._cct * (1.0 + self._fb.buffer_gain * (obs.bc - self._fb.buffer_target))
        sf = self._table.speed_for_cycle_time(aim, self._cure)
        return min(max(sf, self._lo), self._hi)
