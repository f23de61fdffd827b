"""What a controller is: the observation it sees and the contract it keeps.

A controller picks the robot's speed factor at the start of every robot cycle.
It is any object with

* ``name: str`` — a label for reports;
* ``reset() -> None`` — forget everything before a new run (day, episode);
* ``__call__(observation: Observation) -> float`` — the speed factor SF
  (dimensionless) for the cycle that starts now, within the config's
  ``robot.speed_min .. robot.speed_max``.

The line (:class:`twin.line.Line`) produces the :class:`Observation`; static
and feedback control (:mod:`twin.control.controllers`) and trained DQN
policies (:mod:`twin.dqn.policy`) are controllers, and so is anything a user
writes that keeps this contract (:data:`Controller`, a ``typing.Protocol``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

__all__ = ["Observation", "Controller"]


@dataclass(frozen=True)
class Observation:
    """What a controller sees at the start of a robot cycle (paper §3, plus time).

    Times in seconds; ``bc`` in products.
    """

    ct: float
    """The robot's last cycle time (working time)."""
    tct: float
    """Target cycle time: time left in the shift / products still needed; once the
    shift's target is met, any pace meets it, and TCT is the robot's own last CT."""
    cct: float
    """The collaborator's (human's) last cycle time."""
    it: float
    """Robot idle (blocked) time in the last robot cycle."""
    cit: float
    """Collaborator idle (starved) time during the last robot cycle."""
    sf: float
    """The speed factor of the last cycle."""
    bc: int
    """Products in the buffer now."""
    shift_progress: float
    """Fraction of the current shift elapsed, 0..1."""
    weekday: int
    """0 = Monday .. 6 = Sunday."""
    shift: int
    """The shift's place in the day, 0-based (0 = AM, 1 = midday, 2 = PM by default)."""
    t: float
    """Line time [s]."""
    next_break_s: float = float("inf")
    """Seconds until the next scheduled break begins (the calendar's), or
    until the run ends when no break is left; the line always fills it."""
    operator_phase: int = 5
    """The operator's phase: 0 reach, 1 take, 2 work, 3 put, 4 return; 5 not working (starved
    or away on a break)."""
    operator_phase_left_s: float = 0.0
    """Seconds left in that phase (0 when not working)."""
    upstream_stopped: int = 0
    """1 while an upstream stoppage holds the infeed empty, else 0."""
    upstream_state_s: float = 0.0
    """Seconds since the infeed last changed state (a stoppage began or ended; the run's start)."""


@runtime_checkable
class Controller(Protocol):
    """The controller contract (see the module docstring)."""

    name: str

    def reset(self) -> None:
        """Forget the previous run."""

    def __call__(self, observation: Observation) -> float:
        """The speed factor for the cycle that starts now."""
