"""Forward kinematics from a robot's published Denavit-Hartenberg table.

The catalogue (:mod:`twin.cell.catalogue`) holds each arm's table as its maker publishes it
(Universal Robots, "DH parameters for calculations of kinematics and dynamics",
https://www.universal-robots.com/articles/ur/application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/,
for the UR5e and the UR10e). Standard (distal) Denavit-Hartenberg:
T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i). This is the reference every MJCF arm of the
catalogue is tested against (tests/test_kinematics.py), and what
:mod:`twin.cell.arm_mjcf` builds an arm's MJCF from; it is not used at run time.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["dh_forward", "dh_transform"]


def dh_transform(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """The (4, 4) transform of one DH row at joint angle ``theta`` [rad]."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array([
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0.0, sa, ca, d],
        [0.0, 0.0, 0.0, 1.0],
    ])


def dh_forward(q: npt.ArrayLike, dh, upto: int | None = None) -> np.ndarray:
    """Pose (4, 4) of DH frame ``upto`` (default: the last) in DH frame 0 for joint angles ``q``
    (n,) [rad] of the arm whose table is ``dh`` (a :class:`twin.cell.catalogue.DHTable`)."""
    q = np.asarray(q, dtype=float)
    n = len(dh.d_m) if upto is None else upto
    t = np.eye(4)
    for theta, d, a, alpha in zip(q[:n], dh.d_m[:n], dh.a_m[:n], dh.alpha_rad[:n]):
        t = t @ dh_transform(theta, d, a, alpha)
    return t
