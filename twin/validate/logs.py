"""Real line logs: reading, format detection and checking.

Two formats, detected from the header (docs/validation.md has examples):

(a) **cycles**: one row per station cycle,
    ``station,start,end[,operator,weekday,shift,speed_factor,product_id,energy_wh]``
    (a ``twin simulate --trace`` file is one: ``t_start_s``/``t_end_s`` are read
    as ``start``/``end``, a robot row's blocked wait ``idle_before_s`` is taken
    off its duration and kept as its wait, its ``energy_j`` [J] is read as the
    energy, and its other columns are allowed). Cycles of one station may not
    overlap. ``energy_wh`` is the electricity a power meter measured over the
    row (Wh, a robot cycle and its blocked wait); a cell may be empty (human
    rows, cycles without a reading);
(b) **completions**: ``station,timestamp``, one row per finished part, as a
    part counter gives them. A cycle is the gap between successive completions
    of a station; a gap longer than the break threshold (default
    :func:`stoppage_threshold`) is a stoppage, not a cycle.

The log comes from a CSV file, an Excel sheet, a Parquet file or a database table
(:mod:`twin.validate.sources`). Headers match the twin's names case-insensitively, and
``--columns`` (or the config's ``[log] columns``) maps a plant's own names onto them
(:class:`twin.validate.sources.LogOptions`).

Timestamps are seconds (from the start of the first AM shift, as the twin's own
clock: 0 .. :data:`MAX_LOG_SPAN_S`), ISO 8601 (``2026-03-02T06:00:12`` or with a
space, optionally with a UTC offset ``+01:00`` within :data:`UTC_OFFSET_RANGE_S`),
``02.03.2026 06:00:12``, ``2026/03/02 06:00:12``, a ``--time-format`` (strptime), or a
typed source's datetimes; the same kind in every row. With ``--timezone`` every
timestamp is put on that zone's wall clock (one with an offset converted, one without
read as its local time). A typed source's datetime that carries a zone (a database's
``timestamp with time zone``) is refused without ``--timezone``: the zone the server
returns it in need not be the plant's. For ISO logs
the weekday, shift and time in the shift come from the wall clock as written
(never the machine's time zone), the first shift starting at
``line.day_start_hour``; durations and order come from the real instants when
offsets are given, else from the wall clock. A completions log gives the
completions of each station in time order (a part counter cannot count
backwards). Operators are the log's labels (any text, e.g. ``OP-1117``), resolved to
the config's operator numbers by :func:`operator_ids`. Every problem is a one-line
:class:`TwinError` naming the line (or row) and the column.

The rows are streamed and stored in columns: float64 times, small integer codes for
stations and categories, about 40 bytes a row (8 more for an energy column, 8 more for a
trace's waits).
"""

from __future__ import annotations

import math
import re
from array import array
from dataclasses import dataclass, field
from datetime import date, datetime, timedelta
from decimal import Decimal
from pathlib import Path

import numpy as np

from twin.config import DAYS, SHIFTS
from twin.errors import TwinError
from twin.human.calendar import SECONDS_PER_DAY
from twin.motion.params import CELL_SF_MAX, CELL_SF_MIN
from twin.progress import bar
from twin.validate.sources import LARGE_LOG_ROWS, LogOptions, Source, open_source

__all__ = ["RealLog", "read_log", "stoppage_threshold", "for_station_map", "product_number", "CYCLE_COLUMNS",
           "COMPLETION_COLUMNS",
           "STOPPAGE_FACTOR", "MAX_LOG_SPAN_S", "ISO_YEARS", "LARGE_LOG_ROWS", "UTC_OFFSET_RANGE_S",
           "iso_text", "ENERGY_COLUMNS", "MAX_CYCLE_ENERGY_WH", "J_PER_WH", "TWIN_COLUMNS", "operator_ids",
           "shift_code"]

CYCLE_COLUMNS = ("station", "start", "end", "operator", "weekday", "shift", "speed_factor", "product_id",
                 "energy_wh")
COMPLETION_COLUMNS = ("station", "timestamp")
_ALIASES = {"t_start_s": "start", "t_end_s": "end"}
_TRACE_EXTRA = {"cycle_time_s", "idle_before_s", "buffer_after", "energy_j", "defects", "safety_slowdown_s",
                "protective_stops", "min_separation_m"}
TWIN_COLUMNS = tuple(dict.fromkeys(CYCLE_COLUMNS + COMPLETION_COLUMNS + ("energy_j", "idle_before_s")))
"""The twin's column names that ``--columns`` may map a plant's columns onto."""
J_PER_WH = 3600.0
"""Joules in a watt hour."""
ENERGY_COLUMNS = {"energy_wh": J_PER_WH, "energy_j": 1.0}
"""The energy columns a cycles log may carry (at most one), with their unit in J:
``energy_wh`` a power meter's Wh per cycle, ``energy_j`` a twin trace's J per cycle."""
MAX_CYCLE_ENERGY_WH = 1000.0
"""Most energy one cycle may carry [Wh]: 1 kWh, far above any robot cell's cycle
(the twin's draws about 1 Wh); larger values are joules or a meter's running total."""

STOPPAGE_FACTOR = 5.0
"""A completion gap longer than this x the median gap of its station is a stoppage."""
MAX_LOG_SPAN_S = 10 * 365.25 * SECONDS_PER_DAY
"""Longest time a log may cover, and largest seconds timestamp [s]: 10 years."""
ISO_YEARS = (1900, 2999)
"""Years an ISO 8601 timestamp may carry."""
UTC_OFFSET_RANGE_S = (-12 * 3600.0, 14 * 3600.0)
"""UTC offsets a timestamp may carry, -12:00 .. +14:00 (the range of the world's time zones) [s]."""

_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NOT_FINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}
_DIGITS = re.compile(r"[0-9]{1,9}")
_DOTTED = re.compile(r"([0-9]{1,2})\.([0-9]{1,2})\.([0-9]{4})[ T]([0-9]{1,2}):([0-9]{2})"
                     r"(?::([0-9]{2})(?:[.,]([0-9]{1,6}))?)?")
"""``02.03.2026 06:00:53`` (day, month, year: the dotted form of Central Europe)."""
_SLASHED_YMD = re.compile(r"([0-9]{4})/([0-9]{1,2})/([0-9]{1,2})[ T]([0-9]{1,2}):([0-9]{2})"
                          r"(?::([0-9]{2})(?:[.,]([0-9]{1,6}))?)?")
_SLASHED_AMBIGUOUS = re.compile(r"[0-9]{1,2}/[0-9]{1,2}/[0-9]{4}\b.*")
_DAY_NAMES = {**{d: i for i, d in enumerate(DAYS)},
              **{d: i for i, d in enumerate(("monday", "tuesday", "wednesday", "thursday", "friday", "saturday",
                                             "sunday"))}}
_EPOCH_ORDINAL = datetime(1970, 1, 1).toordinal()
_TOUCHING_S = 1e-6
"""Cycles of one station overlap when one starts more than this before the previous ends [s]."""


def iso_text(d: datetime) -> str:
    """``d`` in ISO 8601 with as many fractional digits as it needs (none, 3 or 6)."""
    spec = "seconds" if not d.microsecond else "milliseconds" if not d.microsecond % 1000 else "microseconds"
    return d.isoformat(timespec=spec)


def _offset_text(seconds: float) -> str:
    """A UTC offset as ``+HH:MM`` (``+HH:MM:SS`` when it has seconds)."""
    sign = "-" if seconds < 0 else "+"
    m, s = divmod(round(abs(seconds)), 60)
    h, m = divmod(m, 60)
    return f"{sign}{h:02d}:{m:02d}" + (f":{s:02d}" if s else "")


def stoppage_threshold(gaps: np.ndarray) -> float:
    """The default stoppage threshold for completion ``gaps`` (k,) [s]: :data:`STOPPAGE_FACTOR`
    x their median (infinite when there are none). Used for real and twin gaps alike."""
    return STOPPAGE_FACTOR * float(np.median(gaps)) if len(gaps) else math.inf


_PRODUCT_DIGITS = re.compile(r"(\d+)\s*$")


def product_number(v) -> int:
    """A ``product_id`` cell's number: the trailing digits of its text (``P-001207`` -> 1207,
    ``42`` -> 42, a float 42.0 -> 42); -1 for an empty cell or one without digits."""
    if isinstance(v, bool) or v is None:
        return -1
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return int(v) if math.isfinite(v) and float(v).is_integer() and v >= 0 else -1
    m = _PRODUCT_DIGITS.search(str(v).strip().removesuffix(".0"))
    return int(m.group(1)) if m and len(m.group(1)) <= 18 else -1


def for_station_map(log: "RealLog", robot_name: str) -> "RealLog":
    """``log`` with the blocked waits (``idle_before_s``) taken off the rows of ``robot_name``,
    the station ``--station-map`` names the robot, and not off any other: reading cannot know
    the map, so it takes them off the station literally named ``robot``; this moves them to
    the mapped one (a robot row spans its blocked wait, other rows start after theirs). The
    same log when it has no such column or the map names ``robot`` anyway. A wait not shorter
    than its row is one line naming the row."""
    import dataclasses

    if log.idle_s is None or log.wait_station == robot_name or log.format != "cycles":
        return log
    end = log.end.copy()
    if log.wait_station is not None and log.wait_s is not None:
        end = end + log.wait_s  # back to the rows as written
    mine = log.rows_of(robot_name)
    idle = np.where(mine, log.idle_s, 0.0)
    bad = np.flatnonzero(mine & (idle >= end - log.start))
    if bad.size:
        k = int(bad[np.argmin(log.line[bad])])
        raise TwinError(f"log {log.path} {log.at(log.line[k])}, column idle_before_s: the wait {idle[k]:g} s is not "
                        f"shorter than the row's duration {end[k] - log.start[k]:g} s (station {robot_name!r}, "
                        "mapped to the twin's robot: its rows span their blocked wait)")
    return dataclasses.replace(log, end=end - idle, wait_s=idle, wait_station=robot_name)


def shift_code(label: str, names: tuple[str, ...] = SHIFTS) -> int | None:
    """The shift a log's label names, its place in the calendar's day ``names`` (lower case; by
    default 0 = AM, 1 = midday, 2 = PM), in any case; None for anything else. The one place a
    shift label is read."""
    t = label.strip().lower()
    return names.index(t) if t in names else None


def operator_ids(labels: tuple[str, ...], mapping: dict[str, int] | None = None,
                 profiles: dict[str, int] | None = None) -> list[int | None]:
    """The config's operator number for each of a log's operator ``labels``: the config's
    ``[log] operators`` ``mapping`` (the plant's id -> number), else an operator profile of
    that ``name`` (``profiles``: lower-case name -> number), else the label's digits
    (``1``, ``07``); None where none applies. The one place an operator label is resolved."""
    mapping = {k.strip(): v for k, v in (mapping or {}).items()}
    lower = {k.lower(): v for k, v in mapping.items()}
    profiles = profiles or {}
    out: list[int | None] = []
    for label in labels:
        if label in mapping:
            out.append(mapping[label])
        elif label.lower() in lower:
            out.append(lower[label.lower()])
        elif label.lower() in profiles:
            out.append(profiles[label.lower()])
        elif _DIGITS.fullmatch(label):
            out.append(int(label))
        else:
            out.append(None)
    return out


@dataclass
class RealLog:
    """A parsed log; arrays (n,) per cycle, times in seconds.

    ``start``/``end`` are real instants from the log's epoch (``end - start`` is
    the duration; for a seconds log, the twin's clock); ``clock`` is the start on
    the log's wall clock from the epoch, which places it in the calendar (the
    same array as ``start`` unless the ISO timestamps carry UTC offsets). For
    completions logs, ``start``/``end`` are the previous and the current
    completion of the station (stoppages already removed and counted).
    """

    path: Path | str
    """The log's name in messages: its file, or its database URL (without a password) and table."""
    format: str
    """"cycles" or "completions"."""
    names: tuple[str, ...]
    """Station names; ``codes`` index them."""
    codes: np.ndarray
    """Station of each cycle, an index into ``names`` (int16)."""
    start: np.ndarray
    end: np.ndarray
    clock: np.ndarray
    line: np.ndarray
    """Line (or row) of the source each cycle comes from (a completions cycle: its second completion), int32."""
    operator: np.ndarray | None
    """Operator number, -1 for an empty cell (int32); None without the column."""
    weekday: np.ndarray | None
    """0 = Monday .. 4 = Friday, -1 for an empty cell (int8)."""
    shift: np.ndarray | None
    """0 = AM, 1 = midday, 2 = PM, -1 for an empty cell (int8)."""
    speed_factor: np.ndarray | None
    """-1 for an empty cell."""
    iso: bool
    """Timestamps were ISO 8601 (else seconds of the twin's clock)."""
    epoch: float = 0.0
    """For ISO logs: the wall clock of the first AM shift start of the first day, in
    seconds since 1970-01-01T00:00 of the same wall clock (no time zone applied) [s]."""
    stoppages: dict[str, int] = field(default_factory=dict)
    """Gaps dropped as stoppages, per station (completions logs)."""
    stoppage_gaps: list[tuple[str, float, float, int]] = field(default_factory=list)
    """Each gap dropped as a stoppage (completions logs): (station, its start and end on the
    log's clock [s], the line of the completion that ends it)."""
    rows_read: int = 0
    break_threshold_s: float | None = None
    """The ``--break-threshold`` the log was read with (completions logs); None: the default."""
    energy_j: np.ndarray | None = None
    """Electrical energy of each cycle [J] (an ``energy_wh`` cell x 3600), NaN for an
    empty cell; None without an energy column."""
    energy_column: str | None = None
    """The energy column's name (``energy_wh`` or ``energy_j``); None without one."""
    wait_s: np.ndarray | None = None
    """A trace's blocked wait of each robot row (``idle_before_s``, taken off its
    duration) [s], 0 on other rows; None without the column (no waits known)."""
    idle_s: np.ndarray | None = None
    """Every row's ``idle_before_s`` as written [s] (None without the column): what
    :func:`for_station_map` takes off the rows of the station mapped to the robot."""
    wait_station: str | None = None
    """The station whose rows had their ``idle_before_s`` taken off (``wait_s``): the one
    named ``robot`` as read, the mapped robot after :func:`for_station_map`."""
    product: np.ndarray | None = None
    """Each row's product number (the trailing digits of its ``product_id``, int64), -1 for an
    empty cell or one without digits; None without the column."""
    word: str = "line"
    """What messages call a row: ``line`` (a CSV file) or ``row`` (a sheet, a Parquet file, a table)."""
    source: str = "CSV"
    """The kind of source: CSV, Excel sheet, Parquet file or database."""
    operator_labels: tuple[str, ...] = ()
    """The log's operator labels as written (``OP-1117``), one per operator number in
    ``operator_label_ids``; empty without an operator column."""
    operator_label_ids: tuple[int, ...] = ()
    shift_by: str = "either"
    """Which time of a cycle its shift label names (``--shift-by``; :mod:`twin.validate.replay`)."""
    energy_booking: str = "since_previous"
    """What a robot row's energy reading covers: ``since_previous`` (the idle since the robot's
    previous cycle included) or ``cycle`` (``log.energy_booking``)."""

    @property
    def duration(self) -> np.ndarray:
        return self.end - self.start

    @property
    def station(self) -> np.ndarray:
        """Station name of each cycle (n,); built on each call, prefer ``codes`` and :meth:`rows_of`."""
        return np.array(self.names, dtype=object)[self.codes].astype(str) if self.names else np.array([], str)

    def at(self, number: int) -> str:
        """``line 7`` (or ``row 7``): how messages name the source's row ``number``."""
        return f"{self.word} {int(number)}"

    def rows_of(self, name: str) -> np.ndarray:
        """Mask (n,) of the cycles of station ``name`` (all False if the log lacks it)."""
        if name not in self.names:
            return np.zeros(len(self.codes), bool)
        return self.codes == self.names.index(name)

    def counts(self) -> dict[str, int]:
        """Cycles per station name."""
        counts = np.bincount(self.codes, minlength=len(self.names))
        return {name: int(c) for name, c in zip(self.names, counts)}

    def no_cycles_error(self, name: str, twin_name: str) -> TwinError:
        """The one-line error for a mapped station ``name`` (the twin's ``twin_name``)
        without cycles: blaming the stoppage threshold when stoppages took them all,
        else the station map (or the log)."""
        dropped = self.stoppages.get(name, 0)
        if dropped:
            by = (f"--break-threshold {self.break_threshold_s:g} s" if self.break_threshold_s is not None
                  else f"the stoppage threshold ({STOPPAGE_FACTOR:g} x the median gap)")
            return TwinError(f"log {self.path}: station {name!r} (mapped to the twin's {twin_name}) has no cycles "
                             f"left: all {dropped} of its completion gaps are longer than {by} and were dropped "
                             "as stoppages; raise --break-threshold above its cycle time (or leave it out for "
                             f"{STOPPAGE_FACTOR:g} x the median gap)")
        present = sorted(n for n, c in self.counts().items() if c)
        stations = f"its stations are {', '.join(present)}" if present else "it has no cycles of any station"
        return TwinError(f"log {self.path} has no cycles for station {name!r} (mapped to the twin's {twin_name}; "
                         f"a completions log needs two completions of it); {stations}; fix --station-map or "
                         "the log")


def _plain(v) -> str:
    """A typed cell as text: None empty, a whole float without its ``.0`` (Excel keeps
    numbers as floats), text as it is."""
    if v is None:
        return ""
    if type(v) is str:
        return v
    if isinstance(v, float) and v.is_integer():
        return str(int(v))
    if isinstance(v, Decimal) and v == v.to_integral_value():
        return str(int(v))
    return str(v)


def _type_name(v) -> str:
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, datetime):
        return "a timestamp"
    if isinstance(v, date):
        return "a date without a time of day"
    if isinstance(v, timedelta):
        return "a duration"
    if isinstance(v, (bytes, bytearray, memoryview)):
        return "binary data"
    return f"a {type(v).__name__}"


class _Reader:
    """Parses the cells of one log; every error names the source, its line (or row) and
    the column (the plant's name for it, when ``--columns`` mapped it)."""

    def __init__(self, source: Source, options: LogOptions, shift_names: tuple[str, ...] = SHIFTS,
                 working_days: tuple[int, ...] = (0, 1, 2, 3, 4)) -> None:
        self.path = source.name
        self.shift_names = shift_names
        self.working_days = working_days
        self.source = source
        self.word = source.word
        self.typed = source.typed
        self.kind: str | None = None  # "seconds", "naive" or "aware"
        self.kind_at = (0, "")
        self.ref_ordinal: int | None = None  # the day ISO wall clocks count from
        self.comma = source.decimal == ","
        self.decimal_named = options.named("decimal") if "decimal" in options.origin else "sniffed from the file"
        self.time_format = options.time_format
        self.format_named = options.named("time_format")
        self.display: dict[str, str] = {}
        self.zone = None
        self.zone_name = options.timezone
        if options.timezone is not None:
            from zoneinfo import ZoneInfo

            self.zone = ZoneInfo(options.timezone)

    def fail(self, line: int, column: str | None, message: str) -> TwinError:
        if column:
            shown = self.display.get(column)
            column = f"{shown} ({column})" if shown else column
        where = f"{self.word} {line}, column {column}" if column else f"{self.word} {line}"
        return TwinError(f"log {self.path} {where}: {message}")

    def _typed_number(self, v, line: int, column: str) -> float:
        if isinstance(v, bool) or not isinstance(v, (int, float, Decimal)):
            raise self.fail(line, column, f"holds {_type_name(v)} ({_plain(v)[:40]!r}) where a number belongs; "
                            "the column's type is wrong (map another column with --columns, or cast it in --query)")
        x = float(v)
        if not math.isfinite(x):
            raise self.fail(line, column, f"{_plain(v)!r} is not a finite number")
        return x

    def number(self, text, line: int, column: str) -> float:
        """A finite plain (ASCII) decimal number (or a typed source's number)."""
        if type(text) is not str:
            return self._typed_number(text, line, column)
        t = text.strip()
        if self.comma:
            if "." in t and _NUMBER.fullmatch(t):
                raise self.fail(line, column, f"{t!r} has a decimal point, but the log's decimal mark is a comma "
                                f"({self.decimal_named}); give --decimal . if points are decimals")
            t = t.replace(",", ".")
        if _NUMBER.fullmatch(t):
            v = float(t)
            if math.isfinite(v):
                return v
        elif t.lower() not in _NOT_FINITE:
            hint = (" (with a decimal comma, give --decimal ,)"
                    if not self.comma and re.fullmatch(r"[+-]?[0-9]+,[0-9]+", t) else "")
            raise self.fail(line, column, f"{t!r} is not a number{hint}")
        raise self.fail(line, column, f"{t!r} is not a finite number")

    def _kind(self, kind: str, line: int, column: str, text: str) -> None:
        if self.kind is None:
            self.kind, self.kind_at = kind, (line, column)
        elif kind != self.kind:
            first = f"{self.word} {self.kind_at[0]}, column {self.kind_at[1]}"
            if "seconds" in (kind, self.kind):
                raise self.fail(line, column, f"{text!r}: timestamps mix ISO 8601 and seconds ({first} has "
                                f"{'seconds' if self.kind == 'seconds' else 'a date'}); use one kind throughout")
            has = "has a UTC offset" if kind == "aware" else "has no UTC offset"
            raise self.fail(line, column, f"{text!r} {has} but {first} "
                            f"{'does' if self.kind == 'aware' else 'does not'}; give every timestamp an "
                            "offset (e.g. +01:00) or none (or the plant's zone with --timezone)")

    def _seconds(self, v: float, t: str, line: int, column: str) -> tuple[float, float]:
        if not 0.0 <= v <= MAX_LOG_SPAN_S:
            if v < 0:
                raise self.fail(line, column, f"{t} is negative; times in seconds count from the start of "
                                "the first AM shift, so they are >= 0")
            raise self.fail(line, column, f"{t} s is out of range: a log may span at most 10 years "
                            f"({MAX_LOG_SPAN_S:.4g} s)")
        self._kind("seconds", line, column, t)
        return v, v

    def _parse_text_time(self, t: str, line: int, column: str) -> datetime:
        if self.time_format is not None:
            try:
                return datetime.strptime(t, self.time_format)
            except ValueError:
                raise self.fail(line, column, f"{t!r} does not match {self.format_named} "
                                f"{self.time_format!r}") from None
        try:
            return datetime.fromisoformat(t)
        except ValueError:
            pass
        m = _DOTTED.fullmatch(t) or _SLASHED_YMD.fullmatch(t)
        if m:
            a, b, c, hh, mm, ss, frac = m.groups()
            day, month, year = (int(a), int(b), int(c)) if m.re is _DOTTED else (int(c), int(b), int(a))
            try:
                return datetime(year, month, day, int(hh), int(mm), int(ss or 0),
                                int((frac or "0").ljust(6, "0")))
            except ValueError as exc:
                raise self.fail(line, column, f"{t!r} is no real time ({exc})") from None
        if _SLASHED_AMBIGUOUS.fullmatch(t):
            raise self.fail(line, column, f"{t!r} could be day/month or month/day; give the format with "
                            "--time-format (e.g. '%d/%m/%Y %H:%M:%S' or '%m/%d/%Y %H:%M:%S')")
        raise self.fail(line, column, f"{t!r} is neither seconds nor a timestamp the twin reads "
                        "(e.g. 2026-03-02T06:00:12, 2026-03-02 06:00:12 or 02.03.2026 06:00:12); give its format "
                        "with --time-format")

    def time(self, text, line: int, column: str) -> tuple[float, float]:
        """(wall clock, real instant) [s]: seconds as they are, timestamps from the log's first day."""
        if type(text) is str:
            t = text.strip()
            if self.comma and "," in t and _NUMBER.fullmatch(t.replace(",", ".")):
                t = t.replace(",", ".")
            if _NUMBER.fullmatch(t):
                v = float(t)
                if self.kind == "seconds" and 0.0 <= v <= MAX_LOG_SPAN_S:  # every row after the first's
                    return v, v
                return self._seconds(v, t, line, column)
            if t.lower() in _NOT_FINITE:
                raise self.fail(line, column, f"{t!r} is not a finite time")
            if not t:
                raise self.fail(line, column, "the time is empty")
            d = self._parse_text_time(t, line, column)
            typed = False
        elif isinstance(text, datetime):
            d, t, typed = text, text.isoformat(), True
        elif isinstance(text, (int, float, Decimal)) and not isinstance(text, bool):
            v = self._typed_number(text, line, column)
            return self._seconds(v, f"{v:g}", line, column)
        elif text is None:
            raise self.fail(line, column, "the time is empty")
        else:
            raise self.fail(line, column, f"holds {_type_name(text)} ({_plain(text)[:40]!r}) where a timestamp or "
                            "seconds belong; the column's type is wrong")
        if not ISO_YEARS[0] <= d.year <= ISO_YEARS[1]:
            raise self.fail(line, column, f"{t!r}: year {d.year} is out of range {ISO_YEARS[0]}..{ISO_YEARS[1]}")
        if self.zone is not None:
            d = self._in_zone(d, t, line, column)
        elif typed and d.tzinfo is not None:
            off = d.utcoffset()
            raise self.fail(line, column, f"the {self.source.kind} returned {t!r}, a timestamp with a time zone "
                            f"(UTC{_offset_text(off.total_seconds()) if off is not None else ''}); the zone it is "
                            "returned in need not be the plant's: give the plant's zone with --timezone (e.g. "
                            "--timezone Europe/Berlin), or store the plant's local times without a zone")
        offset = d.utcoffset()
        if offset is not None and not UTC_OFFSET_RANGE_S[0] <= offset.total_seconds() <= UTC_OFFSET_RANGE_S[1]:
            lo, hi = (_offset_text(v) for v in UTC_OFFSET_RANGE_S)
            raise self.fail(line, column, f"{t!r}: the UTC offset {_offset_text(offset.total_seconds())} is out "
                            f"of range {lo} .. {hi} (the world's time zones)")
        self._kind("naive" if offset is None else "aware", line, column, t)
        ordinal = d.toordinal()
        if self.ref_ordinal is None:
            self.ref_ordinal = ordinal
        wall = (ordinal - self.ref_ordinal) * SECONDS_PER_DAY + (d.hour * 3600 + d.minute * 60 + d.second) \
            + d.microsecond * 1e-6
        return wall, wall if offset is None else wall - offset.total_seconds()

    def _in_zone(self, d: datetime, t: str, line: int, column: str) -> datetime:
        """``d`` on the wall clock of ``--timezone``: converted when it has a zone, else read as
        that zone's local time (a time the clocks skipped is refused)."""
        from datetime import timezone

        if d.tzinfo is not None:
            return d.astimezone(self.zone)
        local = d.replace(tzinfo=self.zone)
        if local.astimezone(timezone.utc).astimezone(self.zone).replace(tzinfo=None) != d:
            raise self.fail(line, column, f"{t!r} does not exist in {self.zone_name} (the clocks went forward "
                            "over it); fix the time")
        return local

    def render(self, wall: float, instant: float) -> str:
        """A time read by :meth:`time` as the log wrote it: seconds, or ISO 8601 with its offset."""
        if self.kind == "seconds" or self.ref_ordinal is None:
            return f"{wall:g} s"
        d = datetime.fromordinal(self.ref_ordinal) + timedelta(seconds=wall)
        return iso_text(d) + (_offset_text(wall - instant) if self.kind == "aware" else "")

    def weekday(self, text, line: int) -> int:
        t = _plain(text).strip().lower()
        if not t:
            return -1
        day = _DAY_NAMES.get(t)
        if day is None:
            raise self.fail(line, "weekday", f"{_plain(text).strip()!r} is not a weekday (mon .. sun)")
        if day not in self.working_days:
            raise self.fail(line, "weekday", f"{_plain(text).strip()!r} is not a working day of the config "
                            f"(line.working_days: {', '.join(DAYS[d] for d in self.working_days)})")
        return day

    def shift(self, text, line: int) -> int:
        t = _plain(text).strip()
        if not t:
            return -1
        code = shift_code(t, self.shift_names)
        if code is None:
            raise self.fail(line, "shift", f"{t!r} is not a shift of the config ({', '.join(self.shift_names)})")
        return code

    def energy(self, text, line: int, column: str) -> float:
        """A cycle's energy [J] from a cell of ``column`` (:data:`ENERGY_COLUMNS`); NaN when empty."""
        if text is None or (type(text) is str and not text.strip()):
            return math.nan
        v = self.number(text, line, column)
        if v < 0:
            unit = "Wh" if column == "energy_wh" else "J"
            raise self.fail(line, column, f"{v:g} is negative; a cycle's energy is >= 0 {unit}")
        j = v * ENERGY_COLUMNS[column]
        if j > MAX_CYCLE_ENERGY_WH * J_PER_WH:
            if column == "energy_wh":
                raise self.fail(line, column, f"{v:g} Wh is more than {MAX_CYCLE_ENERGY_WH:g} Wh for one cycle; a "
                                "cell is one cycle's energy in Wh (J / 3600), not joules or a meter's running total")
            raise self.fail(line, column, f"{v:g} J is more than {MAX_CYCLE_ENERGY_WH:g} Wh "
                            f"({MAX_CYCLE_ENERGY_WH * J_PER_WH:g} J) for one cycle; a cell is one cycle's energy in J")
        return j

    def speed(self, text, line: int) -> float:
        if text is None or (type(text) is str and not text.strip()):
            return -1.0
        v = self.number(text, line, "speed_factor")
        lo, hi = CELL_SF_MIN, CELL_SF_MAX
        if not lo <= v <= hi:
            raise self.fail(line, "speed_factor", f"{v:g} is outside the cell's physical range {lo:g} .. {hi:g}")
        return v


def _header(source: Source, reader: _Reader, line: int, raw: list, options: LogOptions) -> tuple[list[str], set[int]]:
    """The header as the twin's names (lower case, aliases and ``--columns`` applied) and the
    positions of the ignored columns."""
    plant = {v.strip().lower(): k for k, v in options.columns.items()}
    for twin_name in options.columns:
        if twin_name not in TWIN_COLUMNS:
            raise TwinError(f"{options.named('columns')}: {twin_name!r} is not one of the twin's columns; map onto "
                            f"{', '.join(TWIN_COLUMNS)}")
    names = [_plain(c).strip() for c in raw]
    lower = [n.lower() for n in names]
    for twin_name, col in options.columns.items():
        if col.strip().lower() not in lower:
            raise TwinError(f"log {source.name} {_header_at(source, line)}: {options.named('columns')} maps "
                            f"{twin_name} onto {col!r}, which the log lacks; its columns are {', '.join(names)}")
    ignored = {c.strip().lower() for c in options.ignore}
    out, skip = [], set()
    for k, (name, low) in enumerate(zip(names, lower)):
        if low in ignored:
            skip.add(k)
            out.append("")
            continue
        twin = plant.get(low) or _ALIASES.get(low, low)
        if twin != low or name != twin:
            reader.display[twin] = name
        out.append(twin)
    if names and all(k in skip for k in range(len(names))):
        raise TwinError(f"log {source.name}: every column is ignored ({options.named('ignore')})")
    return out, skip


def _header_at(source: Source, number: int) -> str:
    """Where a source's header is, as messages name it: ``line 1`` (CSV), ``row 3`` (a sheet), ``header``."""
    return f"{source.word} {number}" if number > 0 else "header"


def read_log(path: str | Path, break_threshold_s: float | None = None, day_start_hour: float = 6.0,
             progress: bool = True, options: LogOptions | None = None,
             profiles: dict[str, int] | None = None, shift_names: tuple[str, ...] = SHIFTS,
             working_days: tuple[int, ...] = (0, 1, 2, 3, 4)) -> RealLog:
    """Read and check a log; see the module docstring for the formats.

    Args:
        path: a file (CSV, ``.xlsx``, ``.parquet``) or a database URL (``options``
            names its table or query).
        break_threshold_s: completions logs: a gap longer than this [s] is a
            stoppage (the CLI's ``--break-threshold``); None: :func:`stoppage_threshold`.
        day_start_hour: wall-clock hour of the day's first shift's start, for ISO timestamps
            (``Calendar.day_start_hour``).
        progress: a bar on a terminal for logs of :data:`LARGE_LOG_ROWS` rows or more.
        options: how the log reads (:class:`twin.validate.sources.LogOptions`); None: a
            CSV as the twin writes it, every option sniffed.
        profiles: the config's operator profiles, lower-case name -> number, for
            operator labels that name them (:func:`operator_ids`).
        shift_names: the calendar's shift names in the day's order, lower case
            (``Calendar.names``), which a shift column's labels name.
        working_days: the calendar's worked weekdays (0 = Monday .. 6 = Sunday), which a
            weekday column's labels name.
    """
    options = options or LogOptions()
    if break_threshold_s is not None and not (math.isfinite(break_threshold_s) and break_threshold_s > 0):
        raise TwinError(f"--break-threshold must be a finite number of seconds > 0, got {break_threshold_s}")
    source = open_source(path, options)
    reader = _Reader(source, options, shift_names, working_days)
    rows = source.rows(progress)
    first = next(rows, None)
    name = source.name
    if first is None:
        raise TwinError(f"log {name} is empty; it needs a header line and at least one row")
    header, skip = _header(source, reader, first[0], first[1], options)
    kept = [c for k, c in enumerate(header) if k not in skip]
    cols = set(kept)
    at = _header_at(source, first[0])
    if cols == set(COMPLETION_COLUMNS):
        fmt = "completions"
    elif set(COMPLETION_COLUMNS) <= cols and cols & set(ENERGY_COLUMNS) and not {"start", "end"} & cols:
        column = next(c for c in kept if c in ENERGY_COLUMNS)
        raise TwinError(f"log {name} {at}: column {column!r} needs a cycles log (station,start,end,{column}): "
                        "a completions log's gaps are not the metered cycles")
    elif {"station", "start", "end"} <= cols:
        fmt = "cycles"
        unknown = [c for c in kept if c not in CYCLE_COLUMNS and c not in _TRACE_EXTRA]
        if unknown:
            shown = reader.display.get(unknown[0], unknown[0])
            raise TwinError(f"log {name} {at}: unknown column {shown!r}; a cycles log has "
                            f"{', '.join(CYCLE_COLUMNS)} (the first three required); map a plant's column with "
                            f"--columns (e.g. --columns operator={shown}) or skip it with --ignore-columns {shown}")
    else:
        unknown = [c for c in kept if c not in CYCLE_COLUMNS + COMPLETION_COLUMNS]
        shown = reader.display.get(unknown[0], unknown[0]) if unknown else ""
        hint = (f"unknown column {shown!r}" if unknown else
                f"columns {', '.join(reader.display.get(c, c) for c in kept)} fit neither format")
        raise TwinError(f"log {name} {at}: {hint}; use station,start,end[,...] or station,timestamp, or map the "
                        "plant's names onto them with --columns (e.g. --columns station=Station,start=StartTime,"
                        "end=EndTime)")
    if len(cols) != len(kept):
        twice = next(c for c in kept if kept.count(c) > 1)
        raise TwinError(f"log {name} {at}: column {twice!r} appears twice")
    energy = [c for c in kept if c in ENERGY_COLUMNS]
    if len(energy) > 1:
        raise TwinError(f"log {name} {at}: columns {energy[0]!r} and {energy[1]!r} both give the energy; "
                        "keep one")
    index = {c: i for i, c in enumerate(header) if i not in skip}
    width = len(header)
    if fmt == "cycles":
        log = _read_cycles(name, rows, index, width, reader, day_start_hour, options, profiles)
    else:
        blocks = source.plain_blocks() if width == 2 and hasattr(source, "plain_blocks") else None
        columns = _plain_completions(blocks, index, reader, progress)
        if columns is not None:
            rows.close()
        else:  # the row loop reads the file from its first row, as though the fast path had not tried
            reader.kind, reader.kind_at = None, (0, "")
            columns = _completion_rows(rows, index, width, reader)
        log = _completions_log(name, *columns, reader, break_threshold_s, day_start_hour)
        log.break_threshold_s = break_threshold_s
    if log.rows_read == 0:
        raise TwinError(f"log {name} has a header but no rows")
    log.word, log.source, log.shift_by = source.word, source.kind, options.shift_by
    log.energy_booking = options.energy_booking
    return log


def _checked_width(reader: _Reader, line: int, cells: list, width: int) -> None:
    if len(cells) != width:
        sep = reader.source.separator
        named = f" with separator {sep!r}" if sep is not None else ""
        raise reader.fail(line, None, f"{len(cells)} fields where the header has {width}{named} "
                          "(mixed formats, a broken row or the wrong --separator)")


def _station(cells: list, i: int, codes: dict[str, int], reader: _Reader, line: int) -> int:
    v = cells[i]
    name = (v if type(v) is str else _plain(v)).strip()
    code = codes.get(name)
    if code is None:
        if not name:
            raise reader.fail(line, "station", "the station name is empty")
        if len(codes) >= 32767:
            raise reader.fail(line, "station", "more than 32767 station names")
        code = codes[name] = len(codes)
    return code


def _label(cells: list, i: int, labels: dict[str, int]) -> int:
    """The code of an operator label (-1 for an empty cell), new labels numbered as they come."""
    v = cells[i]
    t = (v if type(v) is str else _plain(v)).strip()
    if not t:
        return -1
    code = labels.get(t)
    if code is None:
        code = labels[t] = len(labels)
    return code


def _resolve_operators(path, codes: np.ndarray, labels: dict[str, int], line: np.ndarray, word: str,
                       options: LogOptions, profiles: dict[str, int] | None) -> tuple[np.ndarray, tuple, tuple]:
    """Operator numbers (n,) from the labels' ``codes`` through :func:`operator_ids`; a label
    that names no operator is one line naming its first row."""
    names = tuple(labels)
    ids = operator_ids(names, options.operators, profiles)
    for k, (label, op) in enumerate(zip(names, ids)):
        if op is None:
            first = int(line[int(np.argmax(codes == k))])
            raise TwinError(f"log {path} {word} {first}, column operator: {label!r} names no operator of the config; "
                            f"map it in the config's [log] table (operators = {{\"{label}\" = 1}}) or name an "
                            f"[[operators]] entry name = \"{label}\"")
    lookup = np.array([*ids, -1], np.int32)  # code -1 (empty) -> -1
    return lookup[codes], names, tuple(int(v) for v in ids)


def _epochs(reader: _Reader, wall_min: float, instant_at_min: float,
            day_start_hour: float) -> tuple[float, float, float]:
    """(epoch as RealLog.epoch, its wall clock and its instant on the reader's scale) for ISO logs."""
    day = math.floor(wall_min / SECONDS_PER_DAY) * SECONDS_PER_DAY + day_start_hour * 3600.0
    wall0 = day if day <= wall_min else day - SECONDS_PER_DAY
    offset = wall_min - instant_at_min
    return (reader.ref_ordinal - _EPOCH_ORDINAL) * SECONDS_PER_DAY + wall0, wall0, wall0 - offset


def _check_span(path, word: str, start: np.ndarray, end: np.ndarray, line: np.ndarray) -> None:
    lo, hi = int(np.argmin(start)), int(np.argmax(end))
    span = float(end[hi] - start[lo])
    if span > MAX_LOG_SPAN_S:
        raise TwinError(f"log {path} {word} {int(line[hi])}: the log spans {span / 86400 / 365.25:.1f} years from "
                        f"{word} {int(line[lo])}; a log may span at most 10 years")


def _read_cycles(path, rows, index, width, reader: _Reader, day_start_hour, options: LogOptions,
                 profiles) -> RealLog:
    i_st, i_start, i_end = index["station"], index["start"], index["end"]
    i_idle = index.get("idle_before_s")
    energy_column = next((c for c in index if c in ENERGY_COLUMNS), None)
    i_energy = index.get(energy_column)
    optional = {name: index.get(name) for name in ("operator", "weekday", "shift", "speed_factor")}
    codes: dict[str, int] = {}
    labels: dict[str, int] = {}
    st, lines = array("h"), array("i")
    wall_s, start, end = array("d"), array("d"), array("d")
    op, wd, sh, sf = array("i"), array("b"), array("b"), array("d")
    energy, waits, idles, products = array("d"), array("d"), array("d"), array("q")
    i_product = index.get("product_id")
    robot = None
    for line, cells in rows:
        _checked_width(reader, line, cells, width)
        code = _station(cells, i_st, codes, reader, line)
        w0, t0 = reader.time(cells[i_start], line, "start")
        _, t1 = reader.time(cells[i_end], line, "end")
        if t1 - t0 <= 0:
            raise reader.fail(line, "end", f"the cycle ends at or before its start (duration {t1 - t0:g} s); "
                              "durations must be positive")
        if i_idle is not None:
            # A twin trace: a robot row spans its blocked wait too; the cycle is the working time.
            idle = reader.number(cells[i_idle], line, "idle_before_s")
            if idle < 0:
                raise reader.fail(line, "idle_before_s", f"{idle:g} is negative; a wait is >= 0 s")
            if robot is None and "robot" in codes:
                robot = codes["robot"]
            if code == robot:
                if idle >= t1 - t0:
                    raise reader.fail(line, "idle_before_s", f"the wait {idle:g} s is not shorter than the row's "
                                      f"duration {t1 - t0:g} s")
                t1 -= idle
            waits.append(idle if code == robot else 0.0)
            idles.append(idle)
        if i_product is not None:
            products.append(product_number(cells[i_product]))
        if i_energy is not None:
            energy.append(reader.energy(cells[i_energy], line, energy_column))
        st.append(code)
        lines.append(line)
        wall_s.append(w0)
        start.append(t0)
        end.append(t1)
        if optional["operator"] is not None:
            op.append(_label(cells, optional["operator"], labels))
        if optional["weekday"] is not None:
            wd.append(reader.weekday(cells[optional["weekday"]], line))
        if optional["shift"] is not None:
            sh.append(reader.shift(cells[optional["shift"]], line))
        if optional["speed_factor"] is not None:
            sf.append(reader.speed(cells[optional["speed_factor"]], line))
    n = len(st)
    names = tuple(codes)
    if n == 0:
        empty = np.empty(0)
        return RealLog(path, "cycles", names, np.empty(0, np.int16), empty, empty, empty, np.empty(0, np.int32),
                       None, None, None, None, False)
    # Views of the arrays' buffers (no copies), shifted in place.
    s, e, w = np.frombuffer(start), np.frombuffer(end), np.frombuffer(wall_s)
    line_arr, code_arr = np.frombuffer(lines, np.int32), np.frombuffer(st, np.int16)
    _check_span(path, reader.word, s, e, line_arr)
    iso = reader.kind != "seconds"
    epoch = 0.0
    clock = s
    if iso:
        k = int(np.argmin(w))
        epoch, wall0, instant0 = _epochs(reader, float(w[k]), float(s[k]), day_start_hour)
        s -= instant0
        e -= instant0
        if reader.kind == "aware":
            w -= wall0
            clock = w
    del w, wall_s
    _check_overlaps(path, reader.word, names, code_arr, s, e, line_arr)
    operator, op_labels, op_ids = None, (), ()
    if optional["operator"] is not None:
        operator, op_labels, op_ids = _resolve_operators(path, np.frombuffer(op, np.int32), labels, line_arr,
                                                         reader.word, options, profiles)

    def col(a: array, dtype, name: str) -> np.ndarray | None:
        return np.frombuffer(a, dtype) if optional[name] is not None else None

    return RealLog(path, "cycles", names, code_arr, s, e, clock, line_arr, operator,
                   col(wd, np.int8, "weekday"), col(sh, np.int8, "shift"), col(sf, np.float64, "speed_factor"),
                   iso, epoch, rows_read=n,
                   energy_j=np.frombuffer(energy) if i_energy is not None else None, energy_column=energy_column,
                   wait_s=np.frombuffer(waits) if i_idle is not None else None, operator_labels=op_labels,
                   operator_label_ids=op_ids, idle_s=np.frombuffer(idles) if i_idle is not None else None,
                   wait_station=("robot" if robot is not None else None) if i_idle is not None else None,
                   product=np.frombuffer(products, np.int64) if i_product is not None else None)


def _check_overlaps(path, word: str, names, codes: np.ndarray, start: np.ndarray, end: np.ndarray,
                    line: np.ndarray) -> None:
    """Refuse a cycle that starts before the previous cycle of its station ended."""
    order = np.lexsort((start, codes))
    c = codes[order]
    same = c[1:] == c[:-1]
    bad = np.flatnonzero(same & (start[order][1:] < end[order][:-1] - _TOUCHING_S))
    if bad.size:
        a, b = order[bad[0]], order[bad[0] + 1]
        raise TwinError(f"log {path} {word} {int(line[b])}, column start: station {names[int(codes[b])]!r} starts a "
                        f"cycle {float(end[a] - start[b]):g} s before its previous cycle ({word} {int(line[a])}) "
                        "ends; cycles of one station cannot overlap (two machines need two station names)")


def _check_completion_order(path, names, codes: np.ndarray, instant: np.ndarray, wall: np.ndarray,
                             line: np.ndarray, reader: _Reader) -> None:
    """Refuse a completion earlier than the previous completion (in the file) of its station
    (one station at a time: a few bytes a row beside the log, not a sort of all of it)."""
    first = None  # (the later row's line, the earlier row, the later row) of the first backward step in the file
    for code in range(len(names)):
        rows = np.flatnonzero(codes == code)  # the station's rows in file order
        back = np.flatnonzero(np.diff(instant[rows]) < 0)
        if back.size:
            j = int(back[np.argmin(line[rows[back + 1]])])
            step = (int(line[rows[j + 1]]), int(rows[j]), int(rows[j + 1]))
            first = step if first is None or step[0] < first[0] else first
        del rows, back
    if first is None:
        return
    _, a, b = first
    word = reader.word
    hint = ("; if the clock was set back (daylight saving), give the timestamps UTC offsets or the plant's zone "
            "with --timezone" if reader.kind == "naive" else "")
    raise TwinError(f"log {path} {word} {int(line[b])}, column timestamp: station {str(names[int(codes[b])])!r} "
                    f"completes at {reader.render(float(wall[b]), float(instant[b]))}, "
                    f"{float(instant[a] - instant[b]):g} s before its previous completion at "
                    f"{reader.render(float(wall[a]), float(instant[a]))} ({word} {int(line[a])}); a part "
                    f"counter's completions of one station come in time order: sort them or fix the time{hint}")


def _plain_completions(blocks, index: dict, reader: _Reader, progress: bool) -> tuple | None:
    """The fast path of :func:`_completion_rows` for a CSV file of two columns, station and
    seconds, that needs no CSV rules (:meth:`twin.validate.sources.CsvSource.plain_blocks`):
    its (station codes by name, station codes, line numbers, wall clocks, instants) as
    arrays, the same as the row loop would give; None as soon as a block holds anything the
    row loop must judge (a quote, a carriage return, a byte beyond ASCII, a line without
    exactly one separator, a blank line, a number with other than digits and one point, one
    beyond :data:`MAX_LOG_SPAN_S`, an empty station name), so that the row loop reads the
    file from its start and names the line. Ten million rows read in about a third of the
    row loop's time (docs/benchmarks.md)."""
    if blocks is None or len(index) != 2 or reader.kind is not None or reader.comma:
        return None
    sep = reader.source.separator.encode("ascii")
    sep_code = sep[0]
    i_st = index["station"]
    codes: dict[str, int] = {}
    by_bytes: dict[bytes, int] = {}
    st, lines, wall_s, ts = array("h"), array("i"), array("d"), array("d")
    pbar = None
    for first_line, block in blocks:
        if block is None or not block.isascii() or b'"' in block:
            return None
        raw = np.frombuffer(block, np.uint8)
        ends, seps = np.flatnonzero(raw == 10), np.flatnonzero(raw == sep_code)
        if len(ends) != len(seps) or not (seps < ends).all() or not (seps[1:] > ends[:-1]).all():
            return None  # a line with other than one separator (a blank line among them)
        if np.count_nonzero(raw < 32) != len(ends) + (len(seps) if sep_code < 32 else 0):
            return None  # a control character: a carriage return, a NUL, ...
        cells = block.replace(b"\n", sep).split(sep)
        names, stamps = cells[i_st:-1:2], cells[1 - i_st:-1:2]
        if b"".join(stamps).translate(None, b"0123456789."):
            return None
        try:
            t = np.array(stamps, dtype=float)
        except ValueError:  # empty, or more than one point
            return None
        if not (t <= MAX_LOG_SPAN_S).all():
            return None
        for name in dict.fromkeys(names):  # the block's station cells, new ones in the order they come
            if name not in by_bytes:
                text = name.decode("ascii").strip()
                if not text or len(codes) >= 32767:
                    return None
                by_bytes[name] = codes.setdefault(text, len(codes))
        if not len(st):  # the first row sets the log's kind of time, as the row loop's first does
            reader.time(stamps[0].decode("ascii"), first_line, "timestamp")
        code = by_bytes.get
        st.extend([code(n) for n in names])
        lines.frombytes(np.arange(first_line, first_line + len(names), dtype=np.int32).tobytes())
        ts.frombytes(t.tobytes())
        if len(ts) >= LARGE_LOG_ROWS and pbar is None:
            pbar = bar(None, f"reading {Path(reader.path).name}", "rows", progress, initial=len(ts))
        elif pbar is not None:
            pbar.update(len(names))
    if pbar is not None:
        pbar.close()
    wall_s.frombytes(ts.tobytes())
    return codes, st, lines, wall_s, ts


def _completion_rows(rows, index: dict, width: int, reader: _Reader) -> tuple:
    """(station codes by name, station codes, line numbers, wall clocks, instants) of a
    completions log's ``rows``, one at a time."""
    i_st, i_ts = index["station"], index["timestamp"]
    codes: dict[str, int] = {}
    st, lines, wall_s, ts = array("h"), array("i"), array("d"), array("d")
    time, add_st, add_wall, add_ts, add_line = reader.time, st.append, wall_s.append, ts.append, lines.append
    seen: dict[str, int] = {}  # a station's cell as written -> its code (the cell unstripped: no strip a row)
    for line, cells in rows:  # (its methods bound: this loop runs for every row, 10 million in issue 34)
        if len(cells) != width:
            _checked_width(reader, line, cells, width)
        name = cells[i_st]
        code = seen.get(name) if type(name) is str else None
        if code is None:
            code = _station(cells, i_st, codes, reader, line)
            if type(name) is str:
                seen[name] = code
        add_st(code)
        w, t = time(cells[i_ts], line, "timestamp")
        add_wall(w)
        add_ts(t)
        add_line(line)
    return codes, st, lines, wall_s, ts


def _completions_log(path, codes: dict, st, lines, wall_s, ts, reader: _Reader, break_threshold_s,
                     day_start_hour) -> RealLog:
    """The :class:`RealLog` of a completions log's rows as read (:func:`_completion_rows`)."""
    n = len(st)
    names = tuple(codes)
    code_arr, line_arr = np.frombuffer(st, np.int16), np.frombuffer(lines, np.int32)
    t, w = np.frombuffer(ts), np.frombuffer(wall_s)
    if n == 0:
        empty = np.empty(0)
        return RealLog(path, "completions", names, code_arr, empty, empty, empty, line_arr, None, None, None,
                       None, False)
    _check_span(path, reader.word, t, t, line_arr)
    _check_completion_order(path, names, code_arr, t, w, line_arr, reader)
    iso = reader.kind != "seconds"
    epoch = 0.0
    if iso:  # in place, on the arrays' own buffers
        k = int(np.argmin(w))
        epoch, wall0, instant0 = _epochs(reader, float(w[k]), float(t[k]), day_start_hour)
        t -= instant0
        w -= wall0
    aware = reader.kind == "aware"
    if not aware:  # the wall clock is the instants' (a seconds or a naive log): not kept twice
        del w, wall_s
        w = None
    out = {"codes": [], "start": [], "end": [], "clock": [], "line": []}
    stoppages = {}
    stoppage_list: list[tuple[str, float, float, int]] = []
    for code, name in enumerate(names):
        rows_k = np.flatnonzero(code_arr == code)
        order = rows_k[np.argsort(t[rows_k], kind="stable")]
        tk = t[order]
        gaps = np.diff(tk)
        if gaps.size and np.any(gaps <= 0):
            j = int(np.flatnonzero(gaps <= 0)[0])
            raise TwinError(f"log {path} {reader.word} {int(line_arr[order[j + 1]])}, column timestamp: station "
                            f"{str(name)!r} completes twice at the same instant (also {reader.word} "
                            f"{int(line_arr[order[j]])}); completion gaps must be positive")
        threshold = break_threshold_s if break_threshold_s is not None else stoppage_threshold(gaps)
        keep = gaps <= threshold
        stoppages[name] = int((~keep).sum())
        clock_k = w[order] if aware else tk
        for j in np.flatnonzero(~keep):
            stoppage_list.append((str(name), float(clock_k[j]), float(clock_k[j + 1]), int(line_arr[order][j + 1])))
        out["codes"].append(np.full(int(keep.sum()), code, np.int16))
        out["start"].append(tk[:-1][keep])
        out["end"].append(tk[1:][keep])
        if aware:
            out["clock"].append(w[order][:-1][keep])
        out["line"].append(line_arr[order][1:][keep])
        del rows_k, order, tk, gaps, keep, clock_k
    # The rows as read are let go before the per-station pieces are joined, one column at a time,
    # so that the peak is the log's columns and one more (10 million rows: issue 34 part 5).
    del t, w, code_arr, line_arr, st, lines, ts
    if aware:
        del wall_s
    cat = {}
    for key in list(out):
        cat[key] = np.concatenate(out.pop(key)) if key != "clock" or aware else None
    return RealLog(path, "completions", names, cat["codes"], cat["start"], cat["end"],
                   cat["clock"] if aware else cat["start"], cat["line"], None, None, None, None, iso, epoch,
                   stoppages, stoppage_list, rows_read=n)
