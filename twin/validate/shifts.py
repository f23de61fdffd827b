"""A log's weekday and shift labels against its timestamps: the one check, by the ``--shift-by`` rule.

A plant labels a cycle with the shift (and the working day) it books it to. A cycle that
straddles a shift change (13:59:57 to 14:00:51, the change at 14:00) belongs to one shift
by the plant's rule, and :data:`twin.config.SHIFT_BY` names the rules:

* ``start``: the label names the shift the cycle starts in;
* ``end``: the shift it ends in;
* ``majority``: the shift that holds most of it (the one its midpoint lies in);
* ``either`` (the default): its start's or its end's.

Each reference time is allowed :data:`COLUMN_SLACK_S` either way, so that a time rounded
across a boundary is no contradiction. A label that fits none is one line naming its row.
:func:`check_calendar_labels` also counts the cycles that straddle a shift change and
those of them labelled by their end, for the result (``shift_labels``). The calendar is
given as a function (the replay's), so that a calendar of any shifts plugs in here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from datetime import date, datetime, timedelta

import numpy as np

from twin.config import DAYS, SHIFT_BY
from twin.errors import TwinError
from twin.human.calendar import SECONDS_PER_DAY, Calendar
from twin.validate.logs import RealLog, iso_text

__all__ = ["check_calendar_labels", "COLUMN_SLACK_S", "reference_times"]

COLUMN_SLACK_S = 1.0
"""A weekday or shift cell may name the day or shift of a time this close to its reference
time [s], so that a time rounded across a shift boundary is not a contradiction."""
_END_EPS_S = 1e-6
"""A cycle that ends exactly at a shift change ends in the shift before it."""


def reference_times(rule: str, start: np.ndarray, end: np.ndarray) -> list[np.ndarray]:
    """The wall-clock times [s] (arrays like ``start``) whose shift a label of ``rule`` may name."""
    if rule not in SHIFT_BY:
        raise TwinError(f"--shift-by must be one of {', '.join(SHIFT_BY)}, got {rule!r}")
    last = end - _END_EPS_S
    times = {"start": [start], "end": [last], "majority": [0.5 * (start + end)], "either": [start, last]}[rule]
    return [t + d for t in times for d in (0.0, -COLUMN_SLACK_S, COLUMN_SLACK_S)]


def check_calendar_labels(log: RealLog, epoch_day: int, cal: Calendar,
                          calendar: Callable[[np.ndarray, int, Calendar], tuple]) -> dict:
    """Refuse an ISO log's weekday or shift cell that fits none of its row's reference times
    (:func:`reference_times` of ``log.shift_by``); return ``{"rule", "straddling",
    "labelled_by_end"}`` (cycles whose start and end lie in different shifts, and those of
    them whose shift cell names the end's). ``calendar(t, epoch_day, cal)`` gives (working
    day, civil weekday, time in the day, shift or -1) of wall clocks ``t`` on the shift calendar ``cal``."""
    rule = log.shift_by
    start = log.clock
    end = start + log.duration
    _, _, _, sh_start = calendar(start, epoch_day, cal)
    day_start, _, _, _ = calendar(start, epoch_day, cal)
    day_end, _, _, sh_end = calendar(end - _END_EPS_S, epoch_day, cal)
    straddle = (sh_start != sh_end) | (day_start != day_end)
    labelled_by_end = 0
    if log.shift is not None:
        labelled_by_end = int(np.sum(straddle & (log.shift >= 0) & (log.shift == sh_end) & (log.shift != sh_start)))
    found = []  # (line, column order, column, row)
    refs = reference_times(rule, start, end)
    for rank, (name, column) in enumerate((("weekday", log.weekday), ("shift", log.shift))):
        if column is None:
            continue
        part = 1 if name == "weekday" else 3
        rows = np.flatnonzero(column >= 0)
        ok = np.zeros(len(rows), bool)
        for t in refs:
            ok |= column[rows] == calendar(t[rows], epoch_day, cal)[part]
        bad = rows[~ok]
        if bad.size:
            k = int(bad[np.argmin(log.line[bad])])
            found.append((int(log.line[k]), rank, name, k))
    if found:
        line, _, name, k = min(found)
        raise _mismatch(log, name, k, rule, epoch_day, cal, calendar, bool(straddle[k]))
    return {"rule": rule, "straddling": int(straddle.sum()), "labelled_by_end": labelled_by_end}


def _mismatch(log: RealLog, name: str, k: int, rule: str, epoch_day: int, cal: Calendar, calendar,
              straddles: bool) -> TwinError:
    origin = datetime(1970, 1, 1) + timedelta(seconds=log.epoch)
    start = float(log.clock[k])
    end = start + float(log.duration[k])
    stamp_of = lambda t: iso_text(origin + timedelta(seconds=t))  # noqa: E731
    day_start = origin
    start_text = f"{day_start:%H:%M}" + (f":{day_start:%S}" if day_start.second else "")
    if rule == "end":
        ref, what = end - _END_EPS_S, f"the cycle's end {stamp_of(end)}"
    elif rule == "majority":
        ref, what = 0.5 * (start + end), f"most of the cycle {stamp_of(start)} .. {stamp_of(end)}"
    elif rule == "either" and straddles:
        ref, what = start, None
    else:
        ref, what = start, f"the timestamp {stamp_of(start)}"
    days, _, _, sh = calendar(np.array([ref]), epoch_day, cal)
    tail = "; fix the column or the time" + (
        "" if rule == "either" else ", or choose another --shift-by (either, start, end, majority)")
    if name == "weekday":
        cell = DAYS[int(log.weekday[k])]
        working = date(1970, 1, 1) + timedelta(days=epoch_day + int(days[0]))
        wall = origin + timedelta(seconds=ref)
        if what is None:
            end_day = date(1970, 1, 1) + timedelta(days=epoch_day + math.floor((end - _END_EPS_S) / SECONDS_PER_DAY))
            return TwinError(f"log {log.path} {log.at(log.line[k])}, column weekday: {cell!r} but the cycle from "
                             f"{stamp_of(start)} (in {working:%A}'s working day) to {stamp_of(end)} (in "
                             f"{end_day:%A}'s) is in neither; fix the column or the time")
        if working == wall.date():
            is_ = f"is a {working:%A} (working day from {start_text})"
        else:
            is_ = f"is in {working:%A}'s working day (from {start_text} on {working.isoformat()})"
        return TwinError(f"log {log.path} {log.at(log.line[k])}, column weekday: {cell!r} but {what} {is_}{tail}")
    names = cal.names
    cell = names[int(log.shift[k])]
    starts = cal.describe()
    in_ = lambda code: f"the {names[code]} shift" if code >= 0 else "no shift"  # noqa: E731
    if what is None:
        _, _, _, sh_end = calendar(np.array([end - _END_EPS_S]), epoch_day, cal)
        return TwinError(f"log {log.path} {log.at(log.line[k])}, column shift: {cell!r} but the cycle from "
                         f"{stamp_of(start)} ({in_(int(sh[0]))}) to {stamp_of(end)} ({in_(int(sh_end[0]))}) is in "
                         f"neither ({starts}); fix the column or the time")
    return TwinError(f"log {log.path} {log.at(log.line[k])}, column shift: {cell!r} but {what} is in "
                     f"{in_(int(sh[0]))} ({starts}){tail}")
