"""The routine's parameters, free of MuJoCo so that the config can take its defaults.

:class:`MotionParams` is re-exported by :mod:`twin.motion.routine`, where the
routine uses it; :mod:`twin.config` reads its defaults (``RobotConfig.time_scale``,
``RobotConfig.cure_s``) and the cell's physical speed-factor range from here
without importing MuJoCo.

Two speed-factor ranges exist and must not be confused:

* the **cell's physical range**, ``MotionParams.cell_sf_min`` ..
  ``cell_sf_max`` (0.5 .. 3.0; :data:`CELL_SF_MIN` .. :data:`CELL_SF_MAX` for
  the default cell): what the physics accepts and the calibrated table is
  swept over;
* the **controller's range**, the config's ``robot.speed_min`` ..
  ``robot.speed_max`` (0.5 .. 1.5 by default), within the cell's: what a
  controller or policy may choose.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass

__all__ = ["MotionParams", "VACUUM_DWELLS_PER_CYCLE", "CELL_SF_MIN", "CELL_SF_MAX", "check_speed_factor"]

VACUUM_DWELLS_PER_CYCLE = 6
"""Suction on/off dwells in one cycle of the routine (a test counts them in the paths)."""


@dataclass(frozen=True)
class MotionParams:
    """Parameters of the routine. Their hash (with the MJCF's) keys cached tables.

    Renaming or adding a field changes :meth:`digest`, and so the key of the
    committed calibrated table (a new 40 s sweep); read-only aliases are
    properties, which the digest leaves out.
    """

    time_scale: float = 1.489
    """Multiplies every nominal move duration; calibrated so that CT(SF=1) is the
    case study's 50 s (docs/paper.md) with the cure below. `twin cycle --speed 1` checks it.
    The config's default ``robot.time_scale`` is this value."""
    cure_s: float = 12.0
    """Cure delay after gluing [s]; a fixed process time, not scaled by SF. The
    config's default ``robot.cure_s`` is this value."""
    vacuum_s: float = 0.25
    """Suction build-up or release dwell [s]; a pneumatic time, not scaled by SF."""
    press_hold_s: float = 0.4
    """Dwell holding the press force on the snap-fit [s]; not scaled by SF."""
    clearance_m: float = 0.08
    """Height of approach and lift above a grip or release pose [m]."""
    transit_speed: float = 1.0
    """Nominal mean joint speed of transits at SF = 1 [rad/s]."""
    linear_speed: float = 0.1
    """Nominal TCP speed of approaches and lifts at SF = 1 [m/s]."""
    bead_speed: float = 0.06
    """Nominal TCP speed along the glue bead at SF = 1 [m/s]."""
    min_move_s: float = 0.6
    """Shortest nominal move [s]."""
    v_max: float = math.pi
    """Joint speed limit [rad/s]: 180 deg/s, the UR5e datasheet value for all joints."""
    a_max: float = 8.0
    """Joint acceleration limit [rad/s^2]; UR publishes none, this is a common
    conservative setting of the UR controller."""
    control_dt: float = 0.01
    """Period of the trajectory setpoints [s] (4 physics steps of 2.5 ms)."""
    settle_q_tol: float = 2e-3
    """An operation has settled when every joint is within this of its goal [rad]...
    (the settle tolerances live here, in the routine's parameters, beside the
    success checks' tolerances in :class:`twin.robot.tolerances.SuccessTolerances`)"""
    settle_qd_tol: float = 0.05
    """...and slower than this [rad/s]."""
    settle_timeout_s: float = 3.0
    """Longest wait for settling before the operation counts as a fault [s]."""
    jitter_m: float = 0.003
    """Half-range of the housing's position jitter on the infeed [m]."""
    jitter_rad: float = math.radians(3.0)
    """Half-range of the housing's yaw jitter on the infeed [rad]."""
    cell_sf_min: float = 0.5
    """Smallest speed factor of the cell's physical range; a controller's
    ``robot.speed_min`` must not be below it."""
    cell_sf_max: float = 3.0
    """Largest speed factor of the cell's physical range; a controller's
    ``robot.speed_max`` must not be above it."""

    @property
    def fixed_dwell_s(self) -> float:
        """Time of a cycle's moves that neither SF nor time_scale scales [s]: the
        routine's vacuum dwells (on at the infeed, off in the jig, on at the
        stockpile, off on the cure plate, on there again, off in the slot) and
        the press hold."""
        return VACUUM_DWELLS_PER_CYCLE * self.vacuum_s + self.press_hold_s

    def digest(self) -> str:
        """A short hash of every parameter (field names and values)."""
        text = json.dumps(dataclasses.asdict(self), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


CELL_SF_MIN: float = MotionParams.cell_sf_min
"""The cell's physical speed-factor range, lower end (the default MotionParams')."""
CELL_SF_MAX: float = MotionParams.cell_sf_max
"""The cell's physical speed-factor range, upper end (the default MotionParams')."""


def check_speed_factor(speed_factor: float, params: MotionParams) -> float:
    """Return ``speed_factor`` as a float, or raise TwinError if it is outside the
    cell's physical range (``params.cell_sf_min`` .. ``params.cell_sf_max``)."""
    from twin.errors import TwinError

    try:
        sf = float(speed_factor)
    except (TypeError, ValueError):
        raise TwinError(f"speed factor must be a number, got {speed_factor!r}") from None
    if not (math.isfinite(sf) and params.cell_sf_min <= sf <= params.cell_sf_max):
        raise TwinError(
            f"speed factor {speed_factor} is out of range; use a value from "
            f"{params.cell_sf_min} to {params.cell_sf_max}"
        )
    return sf
