"""The virtual plant: a cell's line run as a plant, serving its events over OPC UA and MQTT.

:class:`LineEvents` steps :class:`twin.line.Line` (the calibrated or the physics backend) one robot
cycle at a time as the plant's clock reaches it, at the SF the plant applies then (the twin's
write-back, where it is on), and turns the line's events into the mapping's signals. The plant's
clock is ``anchor + line time + skew`` [s since the epoch]; it runs ``speed`` times real time.
:class:`ReplayEvents` gives the same signals from a recorded cycles log instead.

Signals from line events: a robot cycle's start (``robot_cycle_start``, and its SF on
``speed_factor``), its end (``robot_cycle_end``; a delivered product raises ``buffer_level``);
the operator's take (``operator_start``, the level down by one, ``operator_present`` true for
:data:`PRESENCE_S`) and done (``operator_end``).
"""

from __future__ import annotations

import heapq
import itertools
import math
from datetime import datetime, timezone

import numpy as np

from twin.errors import TwinError

__all__ = ["LineEvents", "ReplayEvents", "PRESENCE_S", "DEFAULT_ANCHOR", "HISTORY"]

PRESENCE_S = 3.0
"""Seconds the operator is reported in the shared zone from a take: the reach into the buffer [A]."""
DEFAULT_ANCHOR = datetime(2026, 3, 2, 6, 0, tzinfo=timezone.utc).timestamp()
"""The virtual plant's line time 0: Monday 2 March 2026, 06:00 UTC, the first AM shift's start."""
HISTORY = 64
"""Timestamps each history node holds (the last ones)."""


class _Source:
    """A time-ordered source of (plant time [s], signal, value)."""

    def __init__(self, anchor: float, skew_s: float) -> None:
        self.anchor, self.skew_s = anchor, skew_s
        self._heap: list[tuple[float, int, str, object]] = []
        self._seq = itertools.count()
        self.level = 0

    def _push(self, t_line: float, signal: str, value) -> None:
        t = self.anchor + t_line + self.skew_s
        heapq.heappush(self._heap, (t, next(self._seq), signal, t if value is None else value))

    def _fill(self, t_line: float) -> bool:
        """Make sure every event up to line time ``t_line`` is in the heap; False when the source is spent."""
        raise NotImplementedError

    def next_time(self) -> float | None:
        """The plant time of the next event [s]; None when there is none left."""
        while not self._heap:
            if not self._fill(math.inf if self.spent else self._horizon_hint()):
                return None
        return self._heap[0][0]

    spent = False

    def _horizon_hint(self) -> float:
        return math.inf

    def until(self, plant_t: float) -> list[tuple[float, str, object]]:
        """Every event with a plant time up to ``plant_t`` [s], in order: (time, signal, value)."""
        self._fill(plant_t - self.anchor - self.skew_s)
        out = []
        while self._heap and self._heap[0][0] <= plant_t:
            t, _, s, v = heapq.heappop(self._heap)
            out.append((t, s, v))
        return out


class LineEvents(_Source):
    """The line's events (see the module).

    Args:
        cfg: the config (its cell, buffer, operators, calendar).
        backend: the robot backend.
        rng: the run's generator.
        horizon_s: the line's run [s].
        sf: a callable () -> the SF the plant applies at the next robot cycle's start.
        anchor: the plant time of line time 0 [s since the epoch].
        skew_s: added to every timestamp (a plant clock that is off) [s].
    """

    def __init__(self, cfg: "TwinConfig", backend: "RobotBackend", rng: np.random.Generator, horizon_s: float,
                 sf: "Callable[[], float]", anchor: float = DEFAULT_ANCHOR,
                 skew_s: float = 0.0) -> None:
        from twin.line import Line

        super().__init__(anchor, skew_s)
        self.line = Line(cfg, backend, rng, trace=False, events=True, horizon_s=horizon_s)
        self.sf = sf
        self._i = 0
        self.sf_range = (cfg.robot.speed_min, cfg.robot.speed_max)

    @property
    def spent(self) -> bool:  # type: ignore[override]
        return self.line.done and self._i >= len(self.line.events)

    def _fill(self, t_line: float) -> bool:
        line = self.line
        while not line.done and line.t_robot <= t_line:
            sf = float(self.sf())
            line.step(sf)
            for t, station, what in line.events[self._i:]:
                self._convert(t, station, what, sf)
            self._i = len(line.events)
        return not self.spent or bool(self._heap)

    def next_time(self) -> float | None:
        """The plant time of the next event [s] (stepping the line a cycle at a time); None at the end."""
        while not self._heap and not self.spent:
            self._fill(self.line.t_robot)
        return self._heap[0][0] if self._heap else None

    def _convert(self, t: float, station: str, what: str, sf: float) -> None:
        if station == "robot":
            if what == "start":
                self._push(t, "speed_factor", sf)
                self._push(t, "robot_cycle_start", None)
            elif what in ("deliver", "scrap"):
                self._push(t, "robot_cycle_end", None)
                if what == "deliver":
                    self.level += 1
                    self._push(t, "buffer_level", self.level)
        elif what == "take":
            self.level -= 1
            self._push(t, "operator_start", None)
            self._push(t, "buffer_level", self.level)
            self._push(t, "operator_present", True)
            self._push(t + PRESENCE_S, "operator_present", False)
        elif what == "done":
            self._push(t, "operator_end", None)


class ReplayEvents(_Source):
    """The signals of a recorded cycles log (any log ``twin validate`` reads with ``robot`` and
    ``human`` stations), at the log's own times (``anchor`` is ignored for an ISO log: its instants
    are kept; a seconds log is put at ``anchor``)."""

    def __init__(self, path, anchor: float = DEFAULT_ANCHOR, skew_s: float = 0.0) -> None:
        from twin.validate.logs import read_log

        super().__init__(0.0, skew_s)
        log = read_log(path, progress=False)
        if log.format != "cycles":
            raise TwinError(f"--replay {path}: is a {log.format} log; replay needs a cycles log (station,start,end)")
        names = list(log.names)
        base = log.epoch if log.iso else anchor
        rows = []
        for code, a, b, k in zip(log.codes, log.start, log.end, range(len(log.start))):
            name = names[int(code)]
            sf = None if log.speed_factor is None else float(log.speed_factor[k])
            rows.append((float(a) + base, float(b) + base, name, sf))
        if not any(r[2] == "robot" for r in rows):
            raise TwinError(f"--replay {path}: has no robot rows")
        edges = []
        for a, b, name, sf in rows:
            if name == "robot":
                if sf is not None and math.isfinite(sf):
                    edges.append((a, 0, "speed_factor", sf))
                edges.append((a, 1, "robot_cycle_start", None))
                edges.append((b, 2, "robot_cycle_end", "deliver"))
            elif name == "human":
                edges.append((a, 1, "operator_start", "take"))
                edges.append((b, 2, "operator_end", None))
        edges.sort(key=lambda e: (e[0], e[1]))
        for t, _, signal, v in edges:
            if v == "deliver":
                self.level += 1
                self._push(t, signal, None)
                self._push(t, "buffer_level", self.level)
            elif v == "take":
                self.level = max(self.level - 1, 0)
                self._push(t, signal, None)
                self._push(t, "buffer_level", self.level)
                self._push(t, "operator_present", True)
                self._push(t + PRESENCE_S, "operator_present", False)
            else:
                self._push(t, signal, v)
        self.spent = True
        self.first = self._heap[0][0] if self._heap else 0.0

    def _fill(self, t_line: float) -> bool:
        return bool(self._heap)
