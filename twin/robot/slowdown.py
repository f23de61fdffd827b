"""The safety slowdown swept from the physics: the calibrated backend's surrogate of it.

With ``safety.mode`` on, the arm loses time when the operator's reach (and the
take that follows it) overlaps a robot motion near the buffer. The table holds
the seconds lost (with the protective stops and the smallest separation),
measured in MuJoCo, as a function of

* the speed factor SF (the controllers' grid, 0.5 .. 1.5 by 0.25);
* the operator's cycle time ct (its phases scale with it: 40, 50, 60 s);
* the offset of the take from the start of the robot phase, ``delta`` [s],
  from before the phase (a reach still under way) to its end by 1 s;

for the two phases of a robot cycle apart: the work before the place
(pick, join, glue; the cure is a wait and costs nothing) and the place. Each
row is one physics half-cycle with one operator cycle scheduled at that
offset, the arm placing into slot :data:`SLOT` and the operator reaching into
the same slot, as on the line when a blocked robot places into the slot just
emptied or a starved operator takes the product just placed. An offset far
from the phase gives the loss with the operator at its station (the
baseline).

The line applies it from the two timelines it already has
(:class:`twin.robot.backends.CalibratedBackend`): for each take near a phase,
the loss at its offset, summed over takes for the pre-place work and the
largest one for the place (its baseline otherwise), interpolated in SF,
offset and ct (the separation: the nearest offset's, the smallest of the SF and ct corners).

Which slots: on the line a take that begins before the place (a blocked robot)
empties the very slot the arm then places into, so for offsets up to 0 the
operator reaches into :data:`SLOT`; a take after the place began is of the
oldest product, never in the slot being filled, so for positive offsets the
operator reaches into the neighbouring slot :data:`NEIGHBOUR`. The surrogate
does not know the actual pair of slots on the line, which is why its count of
slowed cycles agrees less well than its lost time (README).

Stored as ``safety_slowdown-<key>.npz`` beside the cycle table (committed for
the shipped configs, else swept into the user's cache).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np

from twin.cell.compose import CELL_XML
from twin.config import TwinConfig
from twin.errors import TwinError

__all__ = ["SlowdownTable", "SPEEDS", "CYCLE_TIMES", "SLOT", "NEIGHBOUR", "PRE_OFFSETS", "PLACE_OFFSETS"]

SPEEDS = (0.5, 0.75, 1.0, 1.25, 1.5)
"""Speed factors of the sweep (the controllers' default range)."""
CYCLE_TIMES = (40.0, 50.0, 60.0)
"""Operator cycle times of the sweep [s]."""
SLOT = 2
"""The buffer slot the arm places into in the sweep (and the operator reaches into before the place)."""
NEIGHBOUR = 3
"""The slot the operator reaches into for a take after the place began."""
PRE_OFFSETS = tuple(float(x) for x in np.arange(-12.0, 46.0, 1.0))
"""Take offsets from the start of the pre-place work [s]."""
PLACE_OFFSETS = tuple(float(x) for x in np.arange(-12.0, 27.0, 1.0))
"""Take offsets from the start of the place [s]."""
_FORMAT = 2


def _sweep_one(args: tuple) -> tuple[int, int, list[float], list[float]]:
    from twin.config import config_from_dict
    from twin.robot.backends import motion_params
    from twin.robot.physics import PhysicsCell

    mjcf, cfg_dict, i_sf, i_ct = args
    cfg = config_from_dict(cfg_dict)
    cell = PhysicsCell(mjcf, motion_params(cfg), energy=cfg.energy, process=cfg.process, safety=cfg.safety,
                       human_motion=cfg.human.motion)
    sf, ct = SPEEDS[i_sf], CYCLE_TIMES[i_ct]
    index = cell.pool.size - 1
    pre, place = [], []

    def measured(ops) -> tuple[float, float, float]:
        seps = [op.min_separation_m for op in ops if op.min_separation_m is not None]
        return (float(sum(op.safety_slowdown_s for op in ops)), float(sum(op.protective_stops for op in ops)),
                min(seps) if seps else np.inf)

    for delta in PRE_OFFSETS:
        cell.reset()
        cell.schedule_human(delta, ct, SLOT, index)
        report = cell.begin_cycle(sf, np.random.default_rng(0))
        pre.append(measured(report.operations if report is not None else cell.pending_operations))
    for delta in PLACE_OFFSETS:
        cell.reset()
        report = cell.begin_cycle(sf, np.random.default_rng(0))
        if report is not None:  # scrapped before the place: no place to slow
            place.append((0.0, 0.0, np.inf))
            continue
        t_place = cell.time_s
        cell.schedule_human(t_place + delta, ct, SLOT if delta <= 0.0 else NEIGHBOUR, index)
        done = cell.finish_cycle(SLOT)
        place.append(measured(done.operations[-1:]))
    return i_sf, i_ct, pre, place


class SlowdownTable:
    """Seconds lost to the safety function (module docstring).

    Arrays: ``pre`` (n_speeds, n_cts, n_pre_offsets, 3) and ``place`` (n_speeds, n_cts,
    n_place_offsets, 3): per row the seconds lost, the protective stops and the
    smallest separation [m] (inf where it was never measured).
    """

    def __init__(self, pre: np.ndarray, place: np.ndarray, key: str) -> None:
        self.pre = np.asarray(pre, float)
        self.place = np.asarray(place, float)
        shape = (len(SPEEDS), len(CYCLE_TIMES))
        if self.pre.shape != shape + (len(PRE_OFFSETS), 3) or self.place.shape != shape + (len(PLACE_OFFSETS), 3):
            raise KeyError("the slowdown table's arrays have the wrong shape")
        self.key = key
        self._speeds, self._cts = np.array(SPEEDS), np.array(CYCLE_TIMES)
        self._pre_x, self._place_x = np.array(PRE_OFFSETS), np.array(PLACE_OFFSETS)

    # -- lookup ----------------------------------------------------------------
    def _interp(self, grid: np.ndarray, offsets: np.ndarray, sf: float, ct: float, delta: float) -> np.ndarray:
        """(seconds lost, stops, separation [m]): bilinear in SF and ct (clipped to the
        grid), linear in the offset; (0, 0, inf) outside the offsets."""
        if not offsets[0] <= delta <= offsets[-1]:
            return np.array([0.0, 0.0, np.inf])

        def weights(axis: np.ndarray, x: float) -> tuple[int, float]:
            x = min(max(x, axis[0]), axis[-1])
            i = min(int(np.searchsorted(axis, x, side="right")) - 1, len(axis) - 2)
            return i, (x - axis[i]) / (axis[i + 1] - axis[i])

        i, wi = weights(self._speeds, sf)
        j, wj = weights(self._cts, ct)
        out = np.zeros(3)
        sep = np.inf
        for a, wa in ((i, 1.0 - wi), (i + 1, wi)):
            for b, wb in ((j, 1.0 - wj), (j + 1, wj)):
                if wa * wb:
                    row = grid[a, b]
                    out[:2] += wa * wb * np.array([np.interp(delta, offsets, row[:, 0]),
                                                   np.interp(delta, offsets, row[:, 1])])
                    k = int(np.argmin(np.abs(offsets - delta)))
                    sep = min(sep, row[k, 2])
        out[2] = sep
        return out

    def pre_effect(self, sf: float, ct: float, delta: float) -> np.ndarray:
        """(seconds lost, stops, separation) of the pre-place work for a take ``delta`` [s] after it began."""
        return self._interp(self.pre, self._pre_x, sf, ct, delta)

    def place_effect(self, sf: float, ct: float, delta: float) -> np.ndarray:
        """(seconds lost, stops, separation) of the place for a take ``delta`` [s] after it began."""
        return self._interp(self.place, self._place_x, sf, ct, delta)

    def place_baseline(self, sf: float, ct: float) -> np.ndarray:
        """(seconds lost, stops, separation) of a place with the operator at its station."""
        return self._interp(self.place, self._place_x, sf, ct, self._place_x[-1])

    # -- storage -----------------------------------------------------------------
    @staticmethod
    def key_for(cfg: TwinConfig, mjcf: Path = CELL_XML) -> str:
        """Hash of the cycle table's key (physics, motion, drive, process), the safety
        parameters, the operator's phase shares and the sweep."""
        from twin.robot.backends import motion_params
        from twin.robot.table import CycleTable

        h = hashlib.sha256()
        h.update(CycleTable.key_for(mjcf, motion_params(cfg), cfg.energy, cfg.process).encode())
        h.update(repr((dataclasses.astuple(cfg.safety), dataclasses.astuple(cfg.human.motion), SPEEDS,
                       CYCLE_TIMES, SLOT, NEIGHBOUR, PRE_OFFSETS, PLACE_OFFSETS, _FORMAT)).encode())
        return h.hexdigest()[:16]

    @classmethod
    def load_or_build(cls, cfg: TwinConfig, mjcf: Path = CELL_XML, directory: Path | None = None,
                      progress=None) -> "SlowdownTable":
        """The table for this config, from disk (committed, or the user's cache) or swept anew."""
        from twin.robot.table import TABLE_DIR, calibration_path

        key = cls.key_for(cfg, mjcf)
        path = calibration_path(f"safety_slowdown-{key}.npz", directory)
        if path.is_file():
            try:
                with np.load(path) as z:
                    return cls(z["pre"], z["place"], key)
            except (OSError, ValueError, KeyError):
                if path.parent == TABLE_DIR:
                    raise TwinError(f"the committed slowdown table {path} is damaged; restore it with "
                                    f"`git checkout -- {path}`") from None
        if progress:
            progress(f"sweeping the physics for the safety slowdown ({len(SPEEDS)} speeds x {len(CYCLE_TIMES)} "
                     f"operator cycle times x {len(PRE_OFFSETS) + len(PLACE_OFFSETS)} offsets; written to {path})")
        table = cls.build(cfg, mjcf, progress=progress is not None)
        from twin.io import write_bytes_atomic

        path.parent.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(path, lambda f: np.savez(f, pre=table.pre, place=table.place))
        return table

    @classmethod
    def build(cls, cfg: TwinConfig, mjcf: Path = CELL_XML, workers: int | None = None,
              progress: bool = False) -> "SlowdownTable":
        """Sweep the physics, one job per (SF, operator cycle time) on Ray (:func:`twin.parallel.map_jobs`)."""
        from twin.config import config_to_dict
        from twin.parallel import map_jobs
        from twin.progress import bar

        if cfg.safety.mode == "off":
            raise TwinError("the safety slowdown is swept for a safety mode; [safety] mode is off")
        jobs = [(str(mjcf), config_to_dict(cfg), i, j) for i in range(len(SPEEDS)) for j in range(len(CYCLE_TIMES))]
        pre = np.zeros((len(SPEEDS), len(CYCLE_TIMES), len(PRE_OFFSETS), 3))
        place = np.zeros((len(SPEEDS), len(CYCLE_TIMES), len(PLACE_OFFSETS), 3))
        with bar(len(jobs), "slowdown sweep", unit="run", progress=progress) as b:
            for i, j, p_pre, p_place in map_jobs(_sweep_one, jobs, workers):
                pre[i, j], place[i, j] = p_pre, p_place
                b.update(1)
        return cls(pre, place, cls.key_for(cfg, mjcf))
