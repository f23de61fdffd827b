"""The shadow: the twin's line state, following the plant's events as they come.

Events (:class:`Event`) carry the plant's own timestamps; cycle times, order and the log come
from them, never from the twin's clock, so a skew between the two clocks changes nothing but
the reported offset (:attr:`Shadow.clock_offset_s`). A duplicate (same signal, same timestamp)
is counted and dropped; an event older than one already seen is put in its place: a late
start still pairs with its end (:meth:`Shadow.ingest`).
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections import deque
from dataclasses import dataclass, field

from twin.live.drift import Cusum, DriftAlert
from twin.live.mapping import KIND, SIGNALS

__all__ = ["Event", "Cycle", "Shadow", "PACE_WINDOW"]

MAX_SEEN = 200_000
"""Events remembered for dropping duplicates; past it the oldest half is forgotten."""
MAX_EDGES = 20_000
"""Starts (and ends) kept per station; past it the oldest half of the paired ones is forgotten."""
PACE_WINDOW = 10
"""Cycles the operator's pace and the robot's mean cycle time are taken over."""
_STATIONS = {"robot_cycle_start": ("robot", 0), "robot_cycle_end": ("robot", 1),
             "operator_start": ("operator", 0), "operator_end": ("operator", 1)}


@dataclass(frozen=True)
class Event:
    """One value from the plant."""

    signal: str
    """One of :data:`twin.live.mapping.SIGNALS`."""
    value: float | int | bool
    """The value: a timestamp [s since the epoch] for the event signals, else the signal's value."""
    plant_t: float
    """The plant's timestamp of the value [s since the epoch] (for the event signals, the value itself)."""
    received_t: float
    """The twin's clock when it arrived [s since the epoch]."""
    received_perf: float = 0.0
    """``time.perf_counter()`` when it arrived (for the latency figures) [s]."""


@dataclass(frozen=True)
class Cycle:
    """One station cycle the shadow paired: start and end on the plant's clock [s since the epoch]."""

    station: str
    start: float
    end: float
    speed_factor: float | None = None

    @property
    def ct(self) -> float:
        """The cycle time [s]."""
        return self.end - self.start


@dataclass
class _Station:
    starts: list[float] = field(default_factory=list)
    ends: list[float] = field(default_factory=list)
    paired: dict[float, float] = field(default_factory=dict)  # start -> end
    ends_paired: set[float] = field(default_factory=set)
    sf_at: dict[float, float] = field(default_factory=dict)  # start -> SF then
    recent: deque = field(default_factory=lambda: deque(maxlen=PACE_WINDOW))
    count: int = 0


class Shadow:
    """The twin's copy of the line's state (see the module).

    Args:
        capacity: the buffer's slots.
        robot_ref: the twin's expected robot cycle time at an SF [s] (a callable SF -> s), the
            drift detector's reference; None: the mean of the first :data:`PACE_WINDOW` cycles.
        operator_ref_s: the twin's expected operator cycle time [s]; None: as above.
        on_cycle: called with each :class:`Cycle` as it is paired (the plant log's writer).
    """

    def __init__(self, capacity: int, robot_ref: "Callable[[float], float] | None" = None,
                 operator_ref_s: float | None = None, on_cycle: "Callable[[Cycle], None] | None" = None,
                 drift: bool = True) -> None:
        self.capacity = capacity
        self.robot_ref = robot_ref
        self.operator_ref_s = operator_ref_s
        self.on_cycle = on_cycle
        self.stations = {"robot": _Station(), "operator": _Station()}
        self.buffer_level: int | None = None
        self._buffer_t = -math.inf
        self.operator_present: bool | None = None
        self._present_t = -math.inf
        self.speed_factor: float | None = None
        self._sf_t = -math.inf
        self._sf_times: list[float] = []
        self._sf_values: list[float] = []
        self.seen: dict[tuple[str, float, object], None] = {}
        """The events taken (signal, plant time, value), oldest first, to drop duplicates."""
        self.counts = {"events": 0, "duplicates": 0, "out_of_order": 0, "rejected": 0}
        self.last_plant_t = -math.inf
        self._offsets: deque = deque(maxlen=200)
        self.drift = {"robot": Cusum("robot"), "operator": Cusum("operator")} if drift else {}
        self.alerts: list[DriftAlert] = []
        self.latencies: list[float] = []
        """Seconds from an event's arrival to the shadow holding it (perf counter), per event."""

    # -- ingest -------------------------------------------------------------------------
    def ingest(self, ev: Event, now_perf: float | None = None) -> list[DriftAlert]:
        """Take one event; the drift alerts it raised (usually none). Returns at once for a duplicate."""
        if ev.signal not in KIND:
            self.counts["rejected"] += 1
            return []
        key = (ev.signal, ev.plant_t, ev.value if ev.signal not in _STATIONS else None)
        if key in self.seen:
            self.counts["duplicates"] += 1
            return []
        self.seen[key] = None
        if len(self.seen) > MAX_SEEN:  # forget the oldest half: a duplicate that late is not expected
            for k in list(itertools.islice(self.seen, MAX_SEEN // 2)):
                del self.seen[k]
        self.counts["events"] += 1
        if ev.plant_t < self.last_plant_t:
            self.counts["out_of_order"] += 1
        self.last_plant_t = max(self.last_plant_t, ev.plant_t)
        self._offsets.append(ev.received_t - ev.plant_t)
        alerts: list[DriftAlert] = []
        if ev.signal in _STATIONS:
            name, end = _STATIONS[ev.signal]
            alerts = self._edge(name, float(ev.value), bool(end))
        elif ev.signal == "buffer_level":
            if ev.plant_t >= self._buffer_t:
                self.buffer_level, self._buffer_t = int(ev.value), ev.plant_t
        elif ev.signal == "operator_present":
            if ev.plant_t >= self._present_t:
                self.operator_present, self._present_t = bool(ev.value), ev.plant_t
        elif ev.signal == "speed_factor":
            i = bisect.bisect_right(self._sf_times, ev.plant_t)
            self._sf_times.insert(i, ev.plant_t)
            self._sf_values.insert(i, float(ev.value))
            if ev.plant_t >= self._sf_t:
                self.speed_factor, self._sf_t = float(ev.value), ev.plant_t
        if ev.received_perf and now_perf is not None:
            self.latencies.append(now_perf - ev.received_perf)
        return alerts

    def sf_at(self, t: float) -> float | None:
        """The SF the plant reported last at or before its timestamp ``t`` [s]."""
        i = bisect.bisect_right(self._sf_times, t + 1e-9)
        return self._sf_values[i - 1] if i else None

    def _edge(self, name: str, t: float, end: bool) -> list[DriftAlert]:
        st = self.stations[name]
        if not end:
            bisect.insort(st.starts, t)
            if name == "robot":
                sf = self.sf_at(t)
                if sf is not None:
                    st.sf_at[t] = sf
            # a late start: the first end after it that no start pairs yet, with no start between
            j = bisect.bisect_right(st.ends, t)  # a cycle lasts: its end is after its start
            if j < len(st.ends) and st.ends[j] not in st.ends_paired:
                k = bisect.bisect_right(st.starts, t)
                if k >= len(st.starts) or st.starts[k] >= st.ends[j]:
                    return self._pair(name, st, t, st.ends[j])
            return []
        bisect.insort(st.ends, t)
        k = bisect.bisect_left(st.starts, t) - 1  # the latest start before it (one at t is the next cycle's)
        if k >= 0 and st.starts[k] not in st.paired:
            return self._pair(name, st, st.starts[k], t)
        return []

    def _prune(self, st: _Station) -> None:
        """Forget the oldest half of a long session's edges (a late event older than that is not paired)."""
        cutoff = st.starts[len(st.starts) // 2]
        st.starts = st.starts[len(st.starts) // 2:]
        st.ends = [e for e in st.ends if e >= cutoff]
        st.paired = {a: b for a, b in st.paired.items() if a >= cutoff}
        st.ends_paired = {e for e in st.ends_paired if e >= cutoff}
        st.sf_at = {a: v for a, v in st.sf_at.items() if a >= cutoff}
        if len(self._sf_times) > MAX_EDGES:
            half = len(self._sf_times) // 2
            self._sf_times, self._sf_values = self._sf_times[half:], self._sf_values[half:]

    def _pair(self, name: str, st: _Station, start: float, end: float) -> list[DriftAlert]:
        st.paired[start] = end
        st.ends_paired.add(end)
        if len(st.starts) > MAX_EDGES:
            self._prune(st)
        sf = st.sf_at.get(start)
        if name == "robot" and sf is None:
            sf = self.sf_at(start)
        cyc = Cycle(name, start, end, sf)
        st.recent.append(cyc.ct)
        st.count += 1
        if self.on_cycle is not None:
            self.on_cycle(cyc)
        ref = self._reference(name, sf)
        if ref is None or name not in self.drift:
            return []
        alert = self.drift[name].update(cyc.ct, ref, end)
        if alert is None:
            return []
        self.alerts.append(alert)
        return [alert]

    def _reference(self, name: str, sf: float | None) -> float | None:
        if name == "robot" and self.robot_ref is not None and sf is not None:
            return float(self.robot_ref(sf))
        if name == "operator" and self.operator_ref_s is not None:
            return self.operator_ref_s
        st = self.stations[name]
        if not hasattr(st, "warm"):
            if len(st.recent) < PACE_WINDOW:
                return None
            st.warm = sum(st.recent) / len(st.recent)
        return st.warm

    # -- views --------------------------------------------------------------------------
    def mean_ct(self, name: str) -> float | None:
        """The mean of the station's last :data:`PACE_WINDOW` cycle times [s]; None before its first."""
        r = self.stations[name].recent
        return sum(r) / len(r) if r else None

    def open_since(self, name: str) -> float | None:
        """The start [s] of the station's cycle in progress (its latest start, unpaired); None when idle."""
        st = self.stations[name]
        if st.starts and st.starts[-1] not in st.paired:
            return st.starts[-1]
        return None

    @property
    def clock_offset_s(self) -> float | None:
        """The twin's clock minus the plant's [s], the smallest over the last 200 events (the least
        delayed one's arrival); None before any event. Large: the two clocks disagree."""
        return min(self._offsets) if self._offsets else None

    def state(self) -> dict:
        """The shadow as a JSON-ready dict."""
        r, o = self.mean_ct("robot"), self.mean_ct("operator")
        return {
            "plant_t": None if self.last_plant_t == -math.inf else self.last_plant_t,
            "buffer_level": self.buffer_level, "capacity": self.capacity,
            "speed_factor": self.speed_factor, "operator_present": self.operator_present,
            "robot_mean_ct_s": r, "robot_cycles": self.stations["robot"].count,
            "operator_mean_ct_s": o, "operator_cycles": self.stations["operator"].count,
            "operator_pace_per_h": 3600.0 / o if o else None,
            "clock_offset_s": self.clock_offset_s, **self.counts,
            "alerts": [a.line() for a in self.alerts[-5:]],
        }
