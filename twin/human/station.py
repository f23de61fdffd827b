"""The manual station (cell 2): a human operator's cycle time, paper eq. 4.

    CT(n, weekday, shift, t) = CT_n x WM_n(weekday) x SM_n(shift) x FM_n(t)

* ``linear`` fatigue (the paper, docs/paper.md): FM rises linearly from 1 at the
  start of the shift to the table's end-of-shift value.
* ``recovery`` fatigue (Jaber & Neumann 2010, "Modelling worker fatigue and
  recovery in dual-resource constrained systems", Computers & Industrial
  Engineering 59(1) 75-84): a fatigue level F in [0, 1) builds while the
  operator works, F <- 1 - (1 - F) exp(-lambda dt), and recovers while the
  operator is starved, F <- F exp(-mu dt). FM = 1 + (FM_end - 1) F / F_shift,
  with F_shift = 1 - exp(-lambda T_shift), so an operator who never waits
  ends the shift at the table's value, as in the linear model, while one who
  is often starved ends it fresher.

T_shift is the length of the operator's own shift (:class:`twin.human.calendar.Calendar`):
in a calendar of shifts of different lengths, each ends at the table's value.

A new operator (a new shift) starts with no fatigue. Per-cycle variability is
a seeded lognormal factor of mean 1 and the configured coefficient of
variation; off by default.

:meth:`HumanStation.work_cycle` is the one implementation of all this: the
line calls it (through :meth:`HumanStation.start_cycle`) and so does
validation, replaying a real log's human cycles.
"""

from __future__ import annotations

import math

import numpy as np

from twin.config import HumanConfig, Operator, TwinConfig
from twin.human.calendar import Calendar, ShiftSlot

__all__ = ["HumanStation", "eq4_cycle_time"]


def eq4_cycle_time(op: Operator, weekday: int, shift: int, fatigue_modifier: float) -> float:
    """Paper eq. 4 [s] for operator ``op`` on ``weekday`` (0 = Mon) in ``shift`` (its place in
    the day, 0 = AM); an operator built without ``shift_modifiers`` has 1.0 for every shift."""
    sm = op.shift_modifiers[shift] if op.shift_modifiers is not None else 1.0
    return op.base_ct_s * op.weekday_modifiers[weekday] * sm * fatigue_modifier


class HumanStation:
    """The operator on duty and their fatigue; gives the cycle time of each product."""

    def __init__(self, cfg: TwinConfig) -> None:
        self._cfg: HumanConfig = cfg.human
        self._operators = {op.id: op for op in cfg.operators}
        self._shift_s = Calendar(cfg.line).lengths_s.tolist()
        self._recovery = cfg.human.fatigue_model == "recovery"
        rec = cfg.human.recovery
        self._lam = rec.fatigue_rate_per_h / 3600.0
        self._mu = rec.recovery_rate_per_h / 3600.0
        self._f_shift = [1.0 - math.exp(-self._lam * length) for length in self._shift_s]
        cv = cfg.human.variability_cv
        self._sigma = math.sqrt(math.log1p(cv * cv)) if cv > 0 else 0.0
        self.reset()

    def reset(self) -> None:
        self._shift_index = -1
        self._fatigue = 0.0
        self._last_t = 0.0

    def _modifier(self, op: Operator, shift: int, shift_start_s: float, t: float) -> tuple[float, float]:
        """(FM, fatigue fraction x) at ``t`` [s] of the day's shift ``shift`` started at ``shift_start_s`` [s]."""
        if not self._recovery:
            progress = min(max((t - shift_start_s) / self._shift_s[shift], 0.0), 1.0)
            return 1.0 + (op.fatigue_end - 1.0) * progress, progress
        f_shift = self._f_shift[shift]
        return 1.0 + (op.fatigue_end - 1.0) * self._fatigue / f_shift, self._fatigue / f_shift

    def fatigue_modifier(self, op: Operator, slot: ShiftSlot, t: float) -> float:
        """FM at line time ``t`` [s] for ``op`` on ``slot`` (call in time order)."""
        return self._modifier(op, slot.shift, slot.start_s, t)[0]

    def work_cycle(self, operator_id: int, weekday: int, shift: int, shift_index: int, shift_start_s: float,
                   t: float, rng: np.random.Generator, worked_s: float | None = None) -> tuple[float, float]:
        """Operator ``operator_id`` takes a product at ``t`` [s]: (cycle time [s], fatigue fraction x).

        Eq. 4 on ``weekday`` (0 = Mon) in ``shift`` (0 = AM) with the config's
        fatigue model, FM = 1 + (FM_end - 1) x (x: the elapsed fraction of the
        shift that started at ``shift_start_s`` [s], linear; F / F_shift,
        recovery), times the variability factor (one normal draw from ``rng``
        when the CV is > 0). Call in time order within a shift: a new
        ``shift_index`` (any number naming the operator's shift) starts free of
        fatigue; the wait since the previous cycle ended recovers. Fatigue then
        builds over ``worked_s`` [s], by default the cycle time drawn (a replay
        of a real log passes the real working time).
        """
        op = self._operators[operator_id]
        if shift_index != self._shift_index:
            self._shift_index = shift_index
            self._fatigue = 0.0
        elif self._recovery:
            self._fatigue *= math.exp(-self._mu * (t - self._last_t))
        fm, x = self._modifier(op, shift, shift_start_s, t)
        ct = eq4_cycle_time(op, weekday, shift, fm)
        if self._sigma > 0.0:
            ct *= math.exp(rng.normal(-0.5 * self._sigma**2, self._sigma))
        worked = ct if worked_s is None else worked_s
        if self._recovery:
            self._fatigue = 1.0 - (1.0 - self._fatigue) * math.exp(-self._lam * worked)
        self._last_t = t + worked
        return ct, x

    def start_cycle(self, slot: ShiftSlot, t: float, rng: np.random.Generator) -> tuple[int, float]:
        """The operator on duty takes a product at ``t`` [s]: (operator id, cycle time [s])."""
        ct, _ = self.work_cycle(slot.operator_id, slot.weekday, slot.shift, slot.index, slot.start_s, t, rng)
        return slot.operator_id, ct
