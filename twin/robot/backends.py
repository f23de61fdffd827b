"""The seam between the line and the physics: robot backends behind one interface.

A backend runs one robot cycle at a speed factor, in two phases, because the
line may hold the robot between them (blocked by a full buffer, the product
in the cup):

* ``begin(t, sf, rng)``: the cycle starts at line time ``t`` [s]; returns the
  working time [s] until the product is ready to place (pick, join, glue,
  cure) and, if the product was lost on the way, the scrapped report;
* ``place(t, slot)``: the place step starts at ``t`` into buffer ``slot``;
  returns the cycle's report.

The line also tells the backend when the human takes a product out of a slot
(``take``) and finishes it (``human_done``), so that the physical buffer
matches the line's.

``physics`` steps MuJoCo for every cycle; ``calibrated`` samples the same
durations from a :class:`~twin.robot.table.CycleTable` swept from the physics.
"""

from __future__ import annotations

from pathlib import Path
from typing import Protocol

import numpy as np

from twin.cell.compose import CELL_XML
from twin.config import TwinConfig
from twin.errors import TwinError
from twin.motion.routine import MotionParams
from twin.robot.physics import PhysicsCell
from twin.robot.table import CycleTable

__all__ = ["RobotBackend", "PhysicsBackend", "CalibratedBackend", "make_backend", "motion_params", "cycle_table",
           "BACKENDS"]

BACKENDS = ("physics", "calibrated")


def motion_params(cfg: TwinConfig) -> MotionParams:
    """The routine's parameters with the config's robot settings."""
    return MotionParams(time_scale=cfg.robot.time_scale, cure_s=cfg.robot.cure_s)


def cycle_table(cfg: TwinConfig, mjcf: Path = CELL_XML, progress=None) -> CycleTable:
    """The robot's measured CT(SF) table for this config's motion parameters and cell
    (committed, cached, or swept; see :mod:`twin.robot.table`). The calibrated
    backend samples it; controllers that invert CT(SF) are given it explicitly."""
    return CycleTable.load_or_build(mjcf, motion_params(cfg), progress=progress)


class RobotBackend(Protocol):
    """Runs one robot cycle at a speed factor and reports its durations (the line's only view of the robot)."""

    name: str

    def reset(self) -> None: ...

    def begin(self, t: float, sf: float, rng: np.random.Generator) -> tuple[float, bool]:
        """Start a cycle at ``t``: (working time to the place step [s], scrapped)."""
        ...

    def place(self, t: float, slot: int) -> tuple[float, bool]:
        """Place into ``slot`` from ``t``: (duration of the place step [s], scrapped)."""
        ...

    def take(self, t: float, slot: int) -> None: ...

    def human_done(self, t: float) -> None: ...

    def expected_cycle_time(self, sf: float) -> float:
        """Mean robot cycle time [s] at ``sf``."""
        ...


class CalibratedBackend:
    """Samples each cycle from the physics-swept table; no physics at run time."""

    name = "calibrated"

    def __init__(self, cfg: TwinConfig, mjcf: Path = CELL_XML, table: CycleTable | None = None,
                 progress=None) -> None:
        self._params = motion_params(cfg)
        self.table = table or cycle_table(cfg, mjcf, progress)
        self._cure = cfg.robot.cure_s
        self._place_s = 0.0
        self._place_scrapped = False

    def reset(self) -> None:
        self._place_s = 0.0

    def begin(self, t: float, sf: float, rng: np.random.Generator) -> tuple[float, bool]:
        pre, place, scrapped, cured = self.table.sample(sf, rng)
        self._place_s, self._place_scrapped = place, scrapped
        if scrapped and not cured:
            return pre, True
        return pre + self._cure, False

    def place(self, t: float, slot: int) -> tuple[float, bool]:
        return self._place_s, self._place_scrapped

    def take(self, t: float, slot: int) -> None:
        pass

    def expected_cycle_time(self, sf: float) -> float:
        return self.table.mean_cycle_time(sf, self._cure)

    def human_done(self, t: float) -> None:
        pass


class PhysicsBackend:
    """Runs every cycle in MuJoCo, the cell's clock kept on the line's."""

    name = "physics"

    def __init__(self, cfg: TwinConfig, mjcf: Path = CELL_XML, table: CycleTable | None = None,
                 progress=None) -> None:
        params = motion_params(cfg)
        self.cell = PhysicsCell(mjcf, params)
        # Only expected_cycle_time reads the table; the physics itself never does.
        self._table = table or cycle_table(cfg, mjcf, progress)

    def reset(self) -> None:
        self.cell.reset()

    def _sync(self, t: float) -> None:
        lag = t - self.cell.time_s
        if lag < -1e-6:
            raise TwinError(f"the line asked the physics to act at t = {t:.3f} s, before its clock {self.cell.time_s:.3f} s")
        self.cell.wait(max(lag, 0.0))

    def begin(self, t: float, sf: float, rng: np.random.Generator) -> tuple[float, bool]:
        self._sync(t)
        report = self.cell.begin_cycle(sf, rng)
        return self.cell.time_s - t, report is not None

    def place(self, t: float, slot: int) -> tuple[float, bool]:
        self._sync(t)
        report = self.cell.finish_cycle(slot)
        return self.cell.time_s - t, report.scrapped

    def take(self, t: float, slot: int) -> None:
        # The arm never touches an occupied slot, so applying a take that the line
        # scheduled while the physics was mid-cycle changes nothing the robot feels.
        self.cell.take_from_buffer(slot)

    def human_done(self, t: float) -> None:
        self.cell.human_done()

    def expected_cycle_time(self, sf: float) -> float:
        return self._table.mean_cycle_time(sf, self.cell.params.cure_s)


def make_backend(name: str, cfg: TwinConfig, mjcf: Path = CELL_XML, table: CycleTable | None = None,
                 progress=None) -> RobotBackend:
    """The backend called ``name`` ("physics" or "calibrated"). (A loaded config already fits
    the cell: :func:`twin.config.check_fits_cell` checks it against the buffer slots that
    :func:`twin.cell.load.load_cell_model` requires of every MJCF.)"""
    if name == "physics":
        return PhysicsBackend(cfg, mjcf, table=table, progress=progress)
    if name == "calibrated":
        return CalibratedBackend(cfg, mjcf, table=table, progress=progress)
    raise TwinError(f"unknown backend {name!r}; use one of {', '.join(BACKENDS)}")

