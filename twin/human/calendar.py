"""The shift calendar.

A working day is three shifts (AM, midday, PM) of ``shift_hours`` each, run back
to back; a week is Monday to Friday. Each shift is staffed by one operator;
the order of operators over the day's shifts rotates weekly through
123 -> 231 -> 312 (docs/paper.md). Line time t = 0 is the start of the first day's
AM shift; the weekend is a pause, so day d spans [d, d + 1) x 3 x shift_hours.
"""

from __future__ import annotations

from dataclasses import dataclass

from twin.config import SHIFTS, WEEKDAYS, LineConfig

__all__ = ["Calendar", "ShiftSlot", "rotate_order", "working_day", "civil_weekday", "SECONDS_PER_DAY",
           "DAYS_PER_WEEK"]

SECONDS_PER_DAY = 86400.0
"""A wall-clock day [s] (real logs' dates; the twin's working day is 3 x shift_hours)."""
DAYS_PER_WEEK = 7
"""A civil week, weekends included (real logs' dates)."""
_EPOCH_WEEKDAY = 3
"""1970-01-01 was a Thursday (0 = Monday)."""


def working_day(first_weekday: int, day: int) -> tuple[int, int]:
    """(weekday 0 = Mon .. 4 = Fri, weeks since the start) of working day ``day``
    (0-based) of a run whose first day is ``first_weekday``; the weekend is a pause."""
    absolute = first_weekday + day
    return absolute % len(WEEKDAYS), absolute // len(WEEKDAYS)


def civil_weekday(epoch_day):
    """Weekday (0 = Monday .. 6 = Sunday) of the date ``epoch_day`` days after
    1970-01-01; an int or an integer array."""
    return (epoch_day + _EPOCH_WEEKDAY) % DAYS_PER_WEEK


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
    """0 = Monday .. 4 = Friday."""
    week: int
    """Weeks since the start (the first simulated day's week is 0)."""
    shift: int
    """0 = AM, 1 = midday, 2 = PM."""
    operator_id: int
    shift_order: str
    start_s: float
    end_s: float

    @property
    def index(self) -> int:
        """Shifts since the start, 0-based."""
        return self.day * len(SHIFTS) + self.shift

    @property
    def weekday_name(self) -> str:
        return WEEKDAYS[self.weekday]

    @property
    def shift_name(self) -> str:
        return SHIFTS[self.shift]


class Calendar:
    """Maps line time [s] to the shift, weekday and operator on duty."""

    def __init__(self, line: LineConfig) -> None:
        self.shift_s = line.shift_hours * 3600.0
        self.day_s = self.shift_s * len(SHIFTS)
        self._first_weekday = WEEKDAYS.index(line.start_weekday)
        self._order = line.shift_order
        self._cache: dict[int, ShiftSlot] = {}

    def shift(self, index: int) -> ShiftSlot:
        """Shift number ``index`` (0-based) since the start."""
        slot = self._cache.get(index)
        if slot is None:
            day, shift = divmod(index, len(SHIFTS))
            weekday, week = working_day(self._first_weekday, day)
            order = rotate_order(self._order, week)
            slot = ShiftSlot(
                day=day,
                weekday=weekday,
                week=week,
                shift=shift,
                operator_id=int(order[shift]),
                shift_order=order,
                start_s=index * self.shift_s,
                end_s=(index + 1) * self.shift_s,
            )
            self._cache[index] = slot
        return slot

    def at(self, t: float) -> ShiftSlot:
        """The shift on duty at line time ``t`` [s] (t >= 0)."""
        return self.shift(int(t // self.shift_s))
