"""The shift calendar: the plant's day of shifts and its working week, on the line's clock.

A working day is the config's shifts (:meth:`twin.config.LineConfig.day_shifts`): by default
three shifts (AM, midday, PM) of ``shift_hours`` each back to back from ``day_start_hour``;
a plant's own ``[[line.shifts]]`` give each its own start, length and breaks. The week is
``line.working_days`` (Monday to Friday by default). Each shift is staffed by one operator;
the day's operators are ``line.shift_order`` in the first week and rotate weekly
(123 -> 231 -> 312, docs/paper.md) unless ``line.rotate_weekly`` is false.

**Line time runs through planned time only.** t = 0 is the start of the first day's first
shift; the shifts of a day follow one another on the line's clock with no gap (a night or a
gap between shifts is no line time), and a day that is not worked is a pause. So day d spans
[d, d + 1) x ``day_s``, ``day_s`` the sum of the day's shift lengths, and every KPI over line
time counts planned time only: a two-shift plant's OEE is not diluted by a shift it does not
run. The wall clock of each shift (``start_hour``) places a real log's timestamps
(:meth:`Calendar.wall_shift`).
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from twin.config import DAYS, LineConfig

__all__ = ["Calendar", "ShiftSlot", "rotate_order", "working_day", "civil_weekday", "hhmm", "SECONDS_PER_DAY",
           "DAYS_PER_WEEK"]

SECONDS_PER_DAY = 86400.0
"""A wall-clock day [s] (real logs' dates; the twin's working day is ``Calendar.day_s``)."""
DAYS_PER_WEEK = 7
"""A civil week, weekends included (real logs' dates)."""
_EPOCH_WEEKDAY = 3
"""1970-01-01 was a Thursday (0 = Monday)."""


def working_day(first_weekday: int, day: int, working_days: tuple[int, ...] = (0, 1, 2, 3, 4)) -> tuple[int, int]:
    """(weekday 0 = Mon .. 6 = Sun, weeks since the start) of working day ``day`` (0-based) of a
    run whose first day is ``first_weekday`` (one of ``working_days``, the worked weekdays in
    week order); the days between are a pause."""
    absolute = working_days.index(first_weekday) + day
    return working_days[absolute % len(working_days)], absolute // len(working_days)


def civil_weekday(epoch_day):
    """Weekday (0 = Monday .. 6 = Sunday) of the date ``epoch_day`` days after
    1970-01-01; an int or an integer array."""
    return (epoch_day + _EPOCH_WEEKDAY) % DAYS_PER_WEEK


def hhmm(hours: float) -> str:
    """A wall-clock hour [h] as ``HH:MM`` (past midnight: the next day's, ``26.5`` -> ``02:30``)."""
    m = round(hours * 60.0) % (24 * 60)
    return f"{m // 60:02d}:{m % 60:02d}"


def rotate_order(order: str, weeks: int) -> str:
    """The shift order ``weeks`` weeks after ``order``: "123" -> "231" -> "312"."""
    k = weeks % len(order)
    return order[k:] + order[:k]


@dataclass(frozen=True)
class ShiftSlot:
    """One shift of the calendar."""

    day: int
    """Working day since the start, 0-based."""
    weekday: int
    """0 = Monday .. 6 = Sunday."""
    week: int
    """Weeks since the start (the first simulated day's week is 0)."""
    shift: int
    """The shift's place in the day, 0-based (0 = AM, 1 = midday, 2 = PM by default)."""
    operator_id: int
    shift_order: str
    """The day's operators, one digit per shift."""
    start_s: float
    end_s: float
    index: int
    """Shifts since the start, 0-based."""
    shift_name: str
    """The shift's name (``am``, ``midday``, ``pm`` by default)."""

    @property
    def length_s(self) -> float:
        """The shift's planned length [s]."""
        return self.end_s - self.start_s

    @property
    def weekday_name(self) -> str:
        return DAYS[self.weekday]


class Calendar:
    """Maps line time [s] to the shift, weekday and operator on duty (module docstring).

    Attributes:
        names: the day's shift names, in order.
        lengths_s: each shift's length (n,) [s].
        offsets_s: each shift's start in the working day's line time (n,) [s].
        wall_starts_s: each shift's wall-clock start after the first shift's start (n,) [s],
            0 for the first; a shift past midnight keeps counting (a night shift from 22:00
            after one from 06:00: 57,600 s).
        day_s: a working day's line time, the shifts' lengths summed [s].
        day_start_hour: the first shift's wall-clock start [h]; a real log's working day
            runs from it.
        working_days: the worked weekdays, 0 = Monday .. 6 = Sunday, in week order.
        breaks_h: each shift's breaks, ((hours into the shift, minutes), ...).
    """

    def __init__(self, line: LineConfig) -> None:
        shifts = line.day_shifts()
        self.names = tuple(s.name.strip().lower() for s in shifts)
        self.lengths_s = np.array([s.hours * 3600.0 for s in shifts])
        self.offsets_s = np.concatenate([[0.0], np.cumsum(self.lengths_s)[:-1]])
        self.day_s = float(self.lengths_s.sum())
        self.day_start_hour = shifts[0].start_hour
        self.wall_starts_s = np.array([((s.start_hour - shifts[0].start_hour) % 24.0) * 3600.0 for s in shifts])
        self.working_days = tuple(DAYS.index(d) for d in line.working_days)
        self.breaks_h = tuple(tuple(zip(s.break_starts_h, s.break_minutes)) for s in shifts)
        self._offsets = self.offsets_s.tolist()
        self._first_weekday = DAYS.index(line.start_weekday)
        self._order = line.shift_order
        self._rotate = line.rotate_weekly
        self._cache: dict[int, ShiftSlot] = {}

    @property
    def shifts_per_day(self) -> int:
        return len(self.names)

    def order_of_week(self, week: int) -> str:
        """The day's operators in week ``week`` (0-based): one digit per shift."""
        return rotate_order(self._order, week) if self._rotate else self._order

    def day_of(self, day: int) -> tuple[int, int]:
        """(weekday 0 = Mon .. 6 = Sun, week) of working day ``day`` (0-based) since the start."""
        return working_day(self._first_weekday, day, self.working_days)

    def shift(self, index: int) -> ShiftSlot:
        """Shift number ``index`` (0-based) since the start."""
        slot = self._cache.get(index)
        if slot is None:
            day, shift = divmod(index, self.shifts_per_day)
            weekday, week = self.day_of(day)
            order = self.order_of_week(week)
            start = day * self.day_s + self._offsets[shift]
            slot = ShiftSlot(day=day, weekday=weekday, week=week, shift=shift, operator_id=int(order[shift]),
                             shift_order=order, start_s=start, end_s=start + float(self.lengths_s[shift]),
                             index=index, shift_name=self.names[shift])
            self._cache[index] = slot
        return slot

    def at(self, t: float) -> ShiftSlot:
        """The shift on duty at line time ``t`` [s] (t >= 0)."""
        day = int(t // self.day_s)
        shift = bisect.bisect_right(self._offsets, t - day * self.day_s) - 1
        return self.shift(day * self.shifts_per_day + max(shift, 0))

    def index_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(shift index since the start (n,) int64, time since that shift began (n,) [s]) of line
        times ``t`` (n,) [s] >= 0; :meth:`at` for an array."""
        day = np.floor(np.asarray(t, float) / self.day_s)
        rest = t - day * self.day_s
        shift = np.maximum(np.searchsorted(self.offsets_s, rest, side="right") - 1, 0)
        return day.astype(np.int64) * self.shifts_per_day + shift, rest - self.offsets_s[shift]

    def breaks(self, horizon_s: float) -> list[tuple[float, float]]:
        """(start [s], length [s]) of every scheduled break that begins before ``horizon_s`` [s]
        of line time (and those of a shift that does), in order."""
        out = []
        n = self.shifts_per_day
        for index in range(int(np.ceil(horizon_s / self.day_s)) * n):
            day, shift = divmod(index, n)
            start = day * self.day_s + self._offsets[shift]
            if start >= horizon_s:
                break
            out += [(start + h * 3600.0, m * 60.0) for h, m in self.breaks_h[shift]]
        return out

    def wall_shift(self, time_of_day_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(the shift each wall-clock time lies in (n,) int64, -1 outside every shift; the time
        since that shift began (n,) [s]) of ``time_of_day_s`` (n,) [s], seconds after the first
        shift's wall-clock start (0 .. 86,400)."""
        t = np.asarray(time_of_day_s, float)
        shift = np.maximum(np.searchsorted(self.wall_starts_s, t, side="right") - 1, 0)
        into = t - self.wall_starts_s[shift]
        return np.where(into < self.lengths_s[shift], shift, -1), into

    def planned_before(self, time_of_day_s: float) -> float:
        """The line time [s] of the working day that has passed by ``time_of_day_s`` [s] after
        the first shift's wall-clock start (a time between shifts: all of the shifts before it)."""
        k = max(int(np.searchsorted(self.wall_starts_s, time_of_day_s, side="right")) - 1, 0)
        return float(self.offsets_s[k] + min(time_of_day_s - self.wall_starts_s[k], self.lengths_s[k]))

    def wall_clock_s(self, t: float) -> float:
        """The plant's wall clock at line time ``t`` [s]: seconds after midnight of the working
        day's date (past 86,400 in a night shift after midnight)."""
        slot = self.at(t)
        return self.day_start_hour * 3600.0 + float(self.wall_starts_s[slot.shift]) + (t - slot.start_s)

    def describe(self) -> str:
        """The day's shifts on the wall clock, e.g. ``am 06:00-14:00, midday 14:00-22:00, pm 22:00-06:00``."""
        return ", ".join(f"{name} {hhmm(self.day_start_hour + w / 3600.0)}-"
                         f"{hhmm(self.day_start_hour + (w + n) / 3600.0)}"
                         for name, w, n in zip(self.names, self.wall_starts_s, self.lengths_s))
