"""Controllers that choose the robot's speed factor at each robot-cycle start.

* ``static``: SF = 1 always, the paper's benchmark.
* ``feedback``: what a practitioner would try before RL. It keeps a running
  estimate of the human's cycle time (exponential filter of the observed CCT)
  and aims the robot's cycle time at it, corrected by the buffer level:

      CT_aim = CCT_est x (1 + k (BC - BC_target))

  (a fuller buffer slows the robot, an emptier one speeds it up), then inverts
  the robot's measured CT(SF) curve (the calibrated table, swept from the
  physics) to get SF, clipped to the config's bounds and to the process
  window's edge that the same sweep measured (``CycleTable.window_edge_sf``:
  it never asks for a speed at which the physics scrapped a product; without
  that cap an empty buffer drives it to the top speed, where every product is
  scrapped and the buffer stays empty). With ``feedback.break_lead_min`` > 0 it
  is told the break schedule: in that many minutes before each scheduled break
  its buffer target is ``feedback.break_target`` (a planner's rule, the
  reference for what anticipating the breaks is worth; off by default, and
  ``feedback-tuned`` is the reactive controller). A trained DQN policy
  is another kind (:mod:`twin.dqn.policy`); :mod:`twin.control.registry` names them all.
"""

from __future__ import annotations

from twin.config import TwinConfig
from twin.control.base import Observation
from twin.robot.backends import motion_params
from twin.robot.table import CycleTable

__all__ = ["StaticController", "FeedbackController", "static_controller", "feedback_controller"]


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
        lead_h = cfg.feedback.break_lead_min / 60.0
        shifts = cfg.line.day_shifts()
        self._shift_h = [s.hours for s in shifts]
        self._before_breaks = [[(max(h - lead_h, 0.0), h) for h in s.break_starts_h] if lead_h > 0 else []
                               for s in shifts]
        self._lo = cfg.robot.speed_min
        self._hi = max(self._lo, min(cfg.robot.speed_max, table.window_edge_sf))
        self._cure = motion_params(cfg).cure_s
        """The cell's waits [s] (the default cell: its cure), which SF does not scale."""
        self._table = table
        self.reset()

    def reset(self) -> None:
        self._cct: float | None = None

    def __call__(self, obs: Observation) -> float:
        target = self._fb.buffer_target
        before = self._before_breaks[obs.shift]
        if before:
            h = obs.shift_progress * self._shift_h[obs.shift]
            if any(lo <= h < hi for lo, hi in before):
                target = self._fb.break_target
        return self.speed_for(obs, target)

    def speed_for(self, obs: Observation, buffer_target: float) -> float:
        """The SF for the cycle that starts now when the buffer should hold
        ``buffer_target`` products (a learner that sets the target calls this; the
        CT estimate is updated as by ``__call__``, once per cycle)."""
        a = self._fb.ct_filter
        self._cct = obs.cct if self._cct is None else (1 - a) * self._cct + a * obs.cct
        aim = self._cct * (1.0 + self._fb.buffer_gain * (obs.bc - buffer_target))
        sf = self._table.speed_for_cycle_time(aim, self._cure)
        return min(max(sf, self._lo), self._hi)


def static_controller(spec: str, cfg: TwinConfig, cycle_times=None) -> StaticController:
    """The registry's builder for ``static``: SF = 1, the paper's benchmark."""
    return StaticController(1.0)


def feedback_controller(spec: str, cfg: TwinConfig, cycle_times: CycleTable) -> FeedbackController:
    """The registry's builder for ``feedback``: it inverts ``cycle_times``, the robot's measured CT(SF)."""
    return FeedbackController(cfg, cycle_times)
