"""Forward kinematics of the UR5e from Universal Robots' published DH table.

Source of every number here: Universal Robots, "DH parameters for calculations of
kinematics and dynamics", UR5e table,
https://www.universal-robots.com/articles/ur/application-installation/dh-parameters-for-calculations-of-kinematics-and-dynamics/

Standard (distal) Denavit-Hartenberg: T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).
This is the reference the MJCF arm is tested against; it is not used at run time.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["UR5E_DH", "UR5E_MASSES", "UR5E_COM", "dh_forward"]

UR5E_DH = np.array(
    [
        # d [m],  a [m],   alpha [rad]
        [0.1625, 0.0, np.pi / 2],
        [0.0, -0.425, 0.0],
        [0.0, -0.3922, 0.0],
        [0.1333, 0.0, np.pi / 2],
        [0.0997, 0.0, -np.pi / 2],
        [0.0996, 0.0, 0.0],
    ]
)
"""(6, 3) rows of (d, a, alpha) for joints 1..6, from UR's DH parameter page."""

UR5E_MASSES = np.array([3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
"""Link masses (6,) [kg], same source."""

UR5E_COM = np.array(
    [
        [0.0, -0.02561, 0.00193],
        [0.2125, 0.0, 0.11336],
        [0.15, 0.0, 0.0265],
        [0.0, -0.0018, 0.01634],
        [0.0, 0.0018, 0.01634],
        [0.0, 0.0, -0.001159],
    ]
)
"""Link centres of mass (6, 3) [m], each in its DH frame i, same source."""


def dh_forward(q: npt.ArrayLike, upto: int = 6) -> np.ndarray:
    """Pose (4, 4) of DH frame ``upto`` in DH frame 0 for joint angles ``q`` (6,) [rad]."""
    q = np.asarray(q, dtype=float)
    t = np.eye(4)
    for theta, (d, a, alpha) in zip(q[:upto], UR5E_DH[:upto]):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        t = t @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return t
