"""Real line logs: reading, format detection and checking.

Two formats, detected from the header (see the README for examples):

(a) **cycles**: one row per station cycle,
    ``station,start,end[,operator,weekday,shift,speed_factor,product_id]``
    (a ``twin simulate --trace`` file is one: ``t_start_s``/``t_end_s`` are read
    as ``start``/``end``, a robot row's blocked wait ``idle_before_s`` is taken
    off its duration, and its other columns are allowed);
(b) **completions**: ``station,timestamp``, one row per finished part, as a
    part counter gives them. A cycle is the gap between successive completions
    of a station; a gap longer than the break threshold is a stoppage, not a cycle.

Timestamps are ISO 8601 (``2026-03-02T06:00:12``; weekday and shift then come
from the date and the time of day, the first shift starting at
``line.day_start_hour``) or seconds (from the start of the first AM shift, as
the twin's own clock). Every problem is a :class:`TwinError` naming the line
and the column.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

import numpy as np

from twin.config import SHIFTS, WEEKDAYS
from twin.errors import TwinError

__all__ = ["RealLog", "read_log", "CYCLE_COLUMNS", "COMPLETION_COLUMNS"]

CYCLE_COLUMNS = ("station", "start", "end", "operator", "weekday", "shift", "speed_factor", "product_id")
COMPLETION_COLUMNS = ("station", "timestamp")
_ALIASES = {"t_start_s": "start", "t_end_s": "end"}
_TRACE_EXTRA = {"cycle_time_s", "idle_before_s", "buffer_after"}


@dataclass
class RealLog:
    """A parsed log; arrays (n,) per row, times in seconds.

    For completions logs, ``start``/``end`` are the previous and the current
    completion of the station (stoppages already removed and counted).
    """

    path: Path
    format: str
    """"cycles" or "completions"."""
    station: np.ndarray
    start: np.ndarray
    end: np.ndarray
    operator: np.ndarray | None
    weekday: np.ndarray | None
    shift: np.ndarray | None
    speed_factor: np.ndarray | None
    iso: bool
    """Timestamps were ISO 8601 (else seconds of the twin's clock)."""
    epoch: float = 0.0
    """For ISO logs: the POSIX time of the first AM shift start of the first day [s]."""
    stoppages: dict[str, int] = field(default_factory=dict)
    """Gaps dropped as stoppages, per station (completions logs)."""
    rows_read: int = 0

    @property
    def duration(self) -> np.ndarray:
        return self.end - self.start


def _parse_time(text: str, line: int, column: str, path: Path) -> tuple[float, bool]:
    text = text.strip()
    try:
        return float(text), False
    except ValueError:
        pass
    try:
        return datetime.fromisoformat(text).timestamp(), True
    except ValueError:
        raise TwinError(f"log {path} line {line}, column {column}: {text!r} is neither seconds nor an "
                        "ISO 8601 timestamp (e.g. 2026-03-02T06:00:12)") from None


def read_log(path: str | Path, break_threshold_s: float | None = None, day_start_hour: float = 6.0,
             shift_hours: float = 8.0) -> RealLog:
    """Read and check a log; see the module docstring for the formats."""
    path = Path(path)
    if not path.is_file():
        raise TwinError(f"log file {path} not found")
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise TwinError(f"log {path} is not a text CSV file") from None
    rows = list(csv.reader(text.splitlines()))
    while rows and not any(c.strip() for c in rows[-1]):
        rows.pop()
    if not rows:
        raise TwinError(f"log {path} is empty; it needs a header line and at least one row")
    header = [_ALIASES.get(c.strip(), c.strip()) for c in rows[0]]
    body = rows[1:]
    if not body:
        raise TwinError(f"log {path} has a header but no rows")
    cols = set(header)
    if cols == set(COMPLETION_COLUMNS):
        fmt = "completions"
    elif {"station", "start", "end"} <= cols:
        fmt = "cycles"
        unknown = [c for c in header if c not in CYCLE_COLUMNS and c not in _TRACE_EXTRA]
        if unknown:
            raise TwinError(f"log {path} line 1: unknown column {unknown[0]!r}; a cycles log has "
                            f"{', '.join(CYCLE_COLUMNS)} (the first three required)")
    else:
        unknown = [c for c in header if c not in CYCLE_COLUMNS + COMPLETION_COLUMNS]
        hint = f"unknown column {unknown[0]!r}" if unknown else f"columns {', '.join(header)} fit neither format"
        raise TwinError(f"log {path} line 1: {hint}; use station,start,end[,...] or station,timestamp")
    if len(set(header)) != len(header):
        raise TwinError(f"log {path} line 1: a column appears twice")
    index = {c: i for i, c in enumerate(header)}
    width = len(header)
    for k, row in enumerate(body, start=2):
        if len(row) != width:
            raise TwinError(f"log {path} line {k}: {len(row)} fields where the header has {width} "
                            "(mixed formats or a broken row)")
    if fmt == "cycles":
        return _read_cycles(path, body, index, day_start_hour, shift_hours)
    return _read_completions(path, body, index, break_threshold_s, day_start_hour)


def _epoch_for(first_ts: float, day_start_hour: float) -> float:
    d = datetime.fromtimestamp(first_ts)
    start = d.replace(hour=0, minute=0, second=0, microsecond=0).timestamp() + day_start_hour * 3600
    return start if start <= first_ts else start - 86400


def _read_cycles(path, body, index, day_start_hour, shift_hours) -> RealLog:
    n = len(body)
    station = np.array([r[index["station"]].strip() for r in body])
    start, end = np.empty(n), np.empty(n)
    iso_flags = set()
    for k, r in enumerate(body):
        start[k], a = _parse_time(r[index["start"]], k + 2, "start", path)
        end[k], b = _parse_time(r[index["end"]], k + 2, "end", path)
        iso_flags.update((a, b))
    if len(iso_flags) > 1:
        raise TwinError(f"log {path}: timestamps mix ISO 8601 and seconds; use one kind throughout")
    bad = np.flatnonzero(end - start <= 0)
    if bad.size:
        k = int(bad[0])
        raise TwinError(f"log {path} line {k + 2}, column end: the cycle ends at or before its start "
                        f"(duration {end[k] - start[k]:g} s); durations must be positive")
    iso = iso_flags == {True}
    epoch = _epoch_for(float(start.min()), day_start_hour) if iso else 0.0

    def optional(name, parse):
        if name not in index:
            return None
        out = []
        for k, r in enumerate(body):
            cell = r[index[name]].strip()
            out.append(parse(cell, k + 2) if cell else -1)
        return np.array(out)

    def p_operator(cell, line):
        if not cell.isdigit():
            raise TwinError(f"log {path} line {line}, column operator: {cell!r} is not an operator number")
        return int(cell)

    def p_weekday(cell, line):
        c = cell.lower()[:3]
        if c not in WEEKDAYS:
            raise TwinError(f"log {path} line {line}, column weekday: {cell!r} is not mon..fri")
        return WEEKDAYS.index(c)

    def p_shift(cell, line):
        c = cell.lower()
        if c not in SHIFTS:
            raise TwinError(f"log {path} line {line}, column shift: {cell!r} is not am, midday or pm")
        return SHIFTS.index(c)

    def p_speed(cell, line):
        try:
            v = float(cell)
        except ValueError:
            raise TwinError(f"log {path} line {line}, column speed_factor: {cell!r} is not a number") from None
        if not 0.0 < v < 10.0:
            raise TwinError(f"log {path} line {line}, column speed_factor: {v} is out of range")
        return v

    speed = optional("speed_factor", p_speed)
    if "idle_before_s" in index and "station" in index:
        # A twin trace: a robot row spans its blocked wait too; the cycle is the working time.
        for k, r in enumerate(body):
            if r[index["station"]].strip() == "robot":
                try:
                    end[k] -= float(r[index["idle_before_s"]])
                except ValueError:
                    raise TwinError(f"log {path} line {k + 2}, column idle_before_s: not a number") from None
    return RealLog(path, "cycles", station, start - epoch, end - epoch, optional("operator", p_operator),
                   optional("weekday", p_weekday), optional("shift", p_shift),
                   None if speed is None else speed.astype(float), iso, epoch, rows_read=n)


def _read_completions(path, body, index, break_threshold_s, day_start_hour) -> RealLog:
    n = len(body)
    station = np.array([r[index["station"]].strip() for r in body])
    ts = np.empty(n)
    iso_flags = set()
    for k, r in enumerate(body):
        ts[k], f = _parse_time(r[index["timestamp"]], k + 2, "timestamp", path)
        iso_flags.add(f)
    if len(iso_flags) > 1:
        raise TwinError(f"log {path}: timestamps mix ISO 8601 and seconds; use one kind throughout")
    iso = iso_flags == {True}
    epoch = _epoch_for(float(ts.min()), day_start_hour) if iso else 0.0
    ts = ts - epoch
    starts, ends, names, stoppages = [], [], [], {}
    for name in dict.fromkeys(station):
        rows = np.flatnonzero(station == name)
        t = ts[rows]
        order = np.argsort(t, kind="stable")
        t = t[order]
        gaps = np.diff(t)
        if gaps.size and np.any(gaps <= 0):
            k = int(rows[order][1:][np.flatnonzero(gaps <= 0)[0]])
            raise TwinError(f"log {path} line {k + 2}, column timestamp: station {name!r} completes twice at "
                            "the same instant; completion gaps must be positive")
        threshold = break_threshold_s if break_threshold_s is not None else (
            5.0 * float(np.median(gaps)) if gaps.size else np.inf)
        keep = gaps <= threshold
        stoppages[name] = int((~keep).sum())
        starts.append(t[:-1][keep])
        ends.append(t[1:][keep])
        names.append(np.full(int(keep.sum()), name))
    return RealLog(path, "completions", np.concatenate(names), np.concatenate(starts), np.concatenate(ends),
                   None, None, None, None, iso, epoch, stoppages, rows_read=n)
