"""Time scaling of joint paths by the speed factor.

A joint path is a polyline of knots ``q[k]`` (K, n) [rad], evenly spaced in a
path parameter ``s`` in [0, 1]. It is timed with the minimum-jerk profile

    s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5,   tau = t / T,

whose peak rate is ``15/8 / T`` and peak acceleration ``10 / sqrt(3) / T^2``.
The duration is the nominal duration divided by the speed factor, then
stretched until no joint exceeds its velocity or acceleration limit:

    T = max(T_nom / SF,  max_j 15/8 * max|dq_j/ds| / v_max_j,  max_j sqrt(10/sqrt(3) * max|dq_j/ds| / a_max_j))

so that the cycle time saturates at high SF instead of going to zero.
(The acceleration bound neglects the polyline's kinks, which are small for the
dense Cartesian segments and absent for two-knot joint moves.)

A duration that is not finite or exceeds :data:`MAX_MOVE_S` (an hour per move)
is refused with a :class:`~twin.errors.TwinError`: it only comes from a broken
path (non-finite knots) or absurd limits, and sampling it would allocate
gigabytes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.errors import TwinError

__all__ = ["JointPath", "duration", "sample", "MAX_MOVE_S"]

PEAK_RATE = 15.0 / 8.0
PEAK_ACCEL = 10.0 / np.sqrt(3.0)
MAX_MOVE_S = 3600.0
"""Longest duration of one move [s]: an hour (the cell's moves take 0.2-5 s)."""


def _check_duration(path: JointPath, total_s: float) -> None:
    if not (math.isfinite(total_s) and 0.0 <= total_s <= MAX_MOVE_S):
        raise TwinError(
            f"the move {path.name!r} would take {total_s:g} s, which is not a duration from 0 to "
            f"{MAX_MOVE_S:g} s (an hour); its joint path or the joint limits (v_max, a_max) are broken"
        )


@dataclass(frozen=True)
class JointPath:
    """A timed joint-space move of the arm.

    Attributes:
        name: what the move does, e.g. ``"descend to housing"``.
        knots: joint positions (K, n) [rad], K >= 2, evenly spaced in s.
        nominal_s: duration at SF = 1 [s], before the limits stretch it.
        suction: suction command held during the move, 0 (off) to 1 (full).
        scaled: whether the speed factor scales it; a vacuum dwell is not.
        role: what the cell's meters watch it for: ``"dispense"`` (the glue bead is laid),
            ``"press"`` (a part is pressed onto another), or ``""``.
    """

    name: str
    knots: np.ndarray
    nominal_s: float
    suction: float
    scaled: bool = True
    role: str = ""

    @property
    def max_slope(self) -> float:
        """max over joints and pieces of |dq/ds| [rad per unit s]."""
        steps = np.abs(np.diff(self.knots, axis=0))
        return float(steps.max() * (len(self.knots) - 1)) if steps.size else 0.0

    @property
    def joint_slopes(self) -> np.ndarray:
        """Per joint, max over pieces of |dq/ds| (n,) [rad per unit s]."""
        steps = np.abs(np.diff(self.knots, axis=0))
        return steps.max(axis=0) * (len(self.knots) - 1) if steps.size else np.zeros(self.knots.shape[1])


def duration(path: JointPath, speed_factor: float, v_max, a_max) -> float:
    """Duration [s] of ``path`` at ``speed_factor``, with joint limits v_max [rad/s]
    and a_max [rad/s^2], each one number or one per joint (n,)."""
    if not path.scaled:
        _check_duration(path, path.nominal_s)
        return path.nominal_s
    slope = path.max_slope
    if np.ndim(v_max) == 0 and np.ndim(a_max) == 0:
        by_speed, by_accel = PEAK_RATE * slope / v_max, float(np.sqrt(PEAK_ACCEL * slope / a_max))
    else:
        slopes = path.joint_slopes
        by_speed = max(PEAK_RATE * s / v for s, v in zip(slopes.tolist(), np.broadcast_to(v_max, slopes.shape)))
        by_accel = max(float(np.sqrt(PEAK_ACCEL * s / a)) for s, a in
                       zip(slopes.tolist(), np.broadcast_to(a_max, slopes.shape)))
    total_s = max(path.nominal_s / speed_factor, by_speed, by_accel)
    if not math.isfinite(slope):  # max() hides a NaN slope if the nominal term comes first
        total_s = math.nan
    _check_duration(path, total_s)
    return total_s


def sample(path: JointPath, total_s: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Reference positions and velocities along ``path`` at t = dt, 2 dt, ... >= total_s.

    Returns:
        (q_ref (N, n) [rad], qd_ref (N, n) [rad/s]); the last row is the path's end
        at rest.

    Raises:
        TwinError: ``total_s`` is not finite or is more than :data:`MAX_MOVE_S`, or
            ``dt`` is not a positive finite step (it would allocate without bound).
    """
    _check_duration(path, total_s)
    if not (math.isfinite(dt) and dt > 0.0) or total_s / dt > MAX_MOVE_S / 1e-3:
        raise TwinError(f"the move {path.name!r} cannot be sampled every {dt:g} s; use a control step "
                        f"of at least 1 ms")
    n = max(1, int(np.ceil(total_s / dt - 1e-9)))
    tau = np.minimum(np.arange(1, n + 1) * dt / total_s, 1.0)
    s = tau**3 * (10.0 - 15.0 * tau + 6.0 * tau**2)
    s_rate = 30.0 * tau**2 * (1.0 - tau) ** 2 / total_s
    pieces = len(path.knots) - 1
    x = s * pieces
    i = np.minimum(x.astype(int), pieces - 1)
    frac = (x - i)[:, None]
    q0 = path.knots[i]
    dq = path.knots[i + 1] - q0
    q_ref = q0 + frac * dq
    qd_ref = dq * (pieces * s_rate)[:, None]
    return q_ref, qd_ref

