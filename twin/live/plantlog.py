"""The live session's plant log: every paired cycle, in the cycles format `twin validate` reads
(:mod:`twin.validate.logs`: ``station,start,end,speed_factor``, ISO 8601 timestamps with their
UTC offset), and the write-back's log (every SF write, its reason and its acknowledgement).

Both are written as they come to a hidden file beside the target (flushed every row) and put
in its place when the session ends, however it ends: what a session received is never lost,
and a half-written log never stands under the target's name.
"""

from __future__ import annotations

import contextlib
import csv
import os
from datetime import datetime, timezone
from pathlib import Path

from twin.io import temp_path

__all__ = ["PlantLog", "WriteLog", "iso_utc", "LOG_HEADER", "WRITE_HEADER"]

LOG_HEADER = ("station", "start", "end", "speed_factor")
WRITE_HEADER = ("wall_time", "requested_sf", "written_sf", "reason", "ack_sf", "round_trip_ms")


def iso_utc(t: float) -> str:
    """The epoch time ``t`` [s] as ISO 8601 in UTC with microseconds (``2026-03-02T06:00:12.500000+00:00``)."""
    return datetime.fromtimestamp(t, timezone.utc).isoformat(timespec="microseconds")


class _Rows:
    def __init__(self, path: str | Path, header: tuple[str, ...]) -> None:
        self.path = Path(path)
        self._tmp = temp_path(self.path)
        self._f = open(self._tmp, "w", encoding="utf-8", newline="")
        self._w = csv.writer(self._f, lineterminator="\n")
        self._w.writerow(header)
        self.rows = 0

    def _row(self, row) -> None:
        self._w.writerow(row)
        self._f.flush()
        self.rows += 1

    def close(self) -> None:
        """Put the file in its place (idempotent)."""
        if self._f.closed:
            return
        self._f.close()
        os.replace(self._tmp, self.path)

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        with contextlib.suppress(OSError):
            self.close()


class PlantLog(_Rows):
    """The cycles log at ``path`` (see the module); station ``operator`` is written ``human``, the
    twin's name for the manual station."""

    def __init__(self, path: str | Path) -> None:
        super().__init__(path, LOG_HEADER)

    def cycle(self, cyc) -> None:
        """Append one :class:`twin.live.shadow.Cycle`."""
        station = "human" if cyc.station == "operator" else cyc.station
        sf = "" if cyc.speed_factor is None or station != "robot" else f"{cyc.speed_factor:.6g}"
        self._row((station, iso_utc(cyc.start), iso_utc(cyc.end), sf))


class WriteLog(_Rows):
    """The write-back's log at ``path``: one row per SF write (see :data:`WRITE_HEADER`)."""

    def __init__(self, path: str | Path) -> None:
        super().__init__(path, WRITE_HEADER)

    def write(self, wall: float, requested: float | None, written: float, reason: str) -> None:
        self._row((iso_utc(wall), "" if requested is None else f"{requested:.6g}", f"{written:.6g}", reason, "", ""))

    def ack(self, wall: float, sf: float, rtt_s: float) -> None:
        self._row((iso_utc(wall), "", "", "ack", f"{sf:.6g}", f"{rtt_s * 1000:.3f}"))
