"""Electrical energy of the robot cell, measured in the physics.

The :class:`EnergyMeter` is a listener on the physics cell
(:mod:`twin.robot.listeners`). After every control step it records the arm
joints' actuator torques ``qfrc_actuator`` [N m] (servo force plus the gravity
compensation the servos carry, ``actuatorgravcomp``) and velocities ``qvel``
[rad/s]; at the end of each move it turns them into the drives' power on the
arm's DC bus with the arm's drive model (:func:`bus_power`; the catalogue's ``[drives]``
of the cell's robot, or the config's ``[energy]`` where it gives them):

    P_bus = sum_j  tau_j qd_j + R_j (tau_j / (k_t,j N_j))^2

the mechanical power of each joint plus the Joule loss of its motor windings
(the motor current is the joint torque over the motor's torque constant and
the gear ratio). The joints share one bus, so braking power of one joint feeds
another; what is left negative goes to the braking resistor, of which the
share ``regen_fraction`` (0 by default) is recovered.

The electricity drawn from the mains (:func:`electrical_j`) adds the
controller's standby power (always on), the vacuum pump while suction is on,
the dispenser while it lays the bead, and divides the drives' energy by the
drive electronics' efficiency. What the physics measures is kept apart from
those four powers as :class:`EnergyParts`, so that the calibrated table stores
the measurement and `twin calibrate` can refit standby power and efficiency
without a new sweep.

Waits (the cure, a robot blocked by a full buffer) are clock jumps: nothing is
stepped, the arm holds its pose. Their energy is the standby power plus the
Joule loss of the holding torques (the torques of the last step, at rest) times
the wait, plus the pump if suction is on.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from twin.config import EnergyConfig
from twin.errors import TwinError
from twin.motion.routine import DISPENSE
from twin.robot.listeners import StepListener

if TYPE_CHECKING:
    import mujoco

    from twin.cell.catalogue import RobotSpec

__all__ = ["EnergyParts", "EnergyMeter", "electrical_j", "joule_coefficients", "bus_power", "resolved_energy",
           "DRIVE_KEYS"]

DRIVE_KEYS = ("gear_ratio", "torque_constant_nm_per_a", "winding_resistance_ohm")
"""The per-joint keys of the drive model: the catalogue's ``[drives]``, which ``[energy]`` may override."""


def resolved_energy(energy: EnergyConfig, robot: "RobotSpec") -> EnergyConfig:
    """``energy`` with every per-joint drive key it leaves empty taken from the catalogue's
    ``robot``; one that it gives must have one entry per joint of the robot.

    Raises:
        TwinError: a drive key with another number of entries than the robot has joints.
    """
    changes = {}
    for key in DRIVE_KEYS:
        given = tuple(getattr(energy, key))
        if not given:
            changes[key] = tuple(getattr(robot.drives, key))
        elif len(given) != robot.n_joints:
            raise TwinError(f"energy.{key} must have {robot.n_joints} entries, one per joint of the cell's "
                            f"{robot.name}, got {len(given)}; leave it out to use the catalogue's "
                            f"(assets/mjcf/{robot.name}/robot.toml)")
    return dataclasses.replace(energy, **changes) if changes else energy


@dataclass(frozen=True)
class EnergyParts:
    """What the physics measured of one stretch of time (an operation, a wait).

    Attributes:
        duration_s: the stretch's length [s].
        drive_j: the drives' bus energy, before the drive electronics' efficiency [J].
        vacuum_s: time with suction on [s].
        dispense_s: time the dispenser ran [s].
    """

    duration_s: float = 0.0
    drive_j: float = 0.0
    vacuum_s: float = 0.0
    dispense_s: float = 0.0

    def __add__(self, other: "EnergyParts") -> "EnergyParts":
        return EnergyParts(self.duration_s + other.duration_s, self.drive_j + other.drive_j,
                           self.vacuum_s + other.vacuum_s, self.dispense_s + other.dispense_s)


def electrical_j(energy: EnergyConfig, parts: EnergyParts) -> float:
    """Electrical energy drawn from the mains [J] for what the physics measured."""
    return (energy.standby_w * parts.duration_s + parts.drive_j / energy.drive_efficiency
            + energy.vacuum_w * parts.vacuum_s + energy.dispenser_w * parts.dispense_s)


def joule_coefficients(energy: EnergyConfig) -> np.ndarray:
    """R / (k_t N)^2 per joint (n,) [W / (N m)^2]: Joule loss per squared joint torque
    (``energy`` resolved for the robot, :func:`resolved_energy`)."""
    r = np.asarray(energy.winding_resistance_ohm, dtype=float)
    kt = np.asarray(energy.torque_constant_nm_per_a, dtype=float)
    n = np.asarray(energy.gear_ratio, dtype=float)
    return r / (kt * n) ** 2


def bus_power(tau: np.ndarray, qd: np.ndarray, coeff: np.ndarray, regen_fraction: float) -> np.ndarray:
    """The drives' power on the DC bus [W], (k,), for joint torques ``tau`` and
    velocities ``qd`` (k, n) [N m, rad/s]; negative (braking) power counts only
    in the share ``regen_fraction``."""
    p = (tau * qd + coeff * tau * tau).sum(axis=-1)
    return np.where(p > 0.0, p, regen_fraction * p)


class EnergyMeter(StepListener):
    """Measures :class:`EnergyParts` per operation, and for waits outside any operation.

    Args:
        energy: the drive model's parameters (resolved for the arm, :func:`resolved_energy`).
        data: the cell's ``MjData``.
        arm_dofs: the arm's dof addresses (n,), base to flange.
        control_dt: the period of a control step [s].
        suction_actuator: actuator id of the suction cup.
    """

    def __init__(self, energy: EnergyConfig, data: "mujoco.MjData", arm_dofs: np.ndarray, control_dt: float,
                 suction_actuator: int) -> None:
        self.energy = energy
        self._coeff = joule_coefficients(energy)
        self._regen = float(energy.regen_fraction)
        self._data = data
        dofs = np.asarray(arm_dofs, dtype=int)
        self._dof = n = len(dofs)
        if len(self._coeff) != n:
            raise TwinError(f"the energy model has {len(self._coeff)} joints, the arm {n}")
        if np.array_equal(dofs, np.arange(dofs[0], dofs[0] + n)):
            a = int(dofs[0])
            # Views into MjData's fixed buffers: reading them costs no indexing per step.
            self._tau, self._qd = data.qfrc_actuator[a:a + n], data.qvel[a:a + n]
        else:
            self._tau, self._qd = None, None
        self._dofs = dofs
        self._dt = float(control_dt)
        self._suction = int(suction_actuator)
        self._buf = np.empty((0, 2 * n))
        self.reset()

    def reset(self) -> None:
        """Forget everything measured."""
        self._op = _Accumulator()
        self._idle = _Accumulator()
        self._n = 0
        self._suction_on = self._dispensing = False
        self.last_hold_w = 0.0
        """Bus power of the holding torques at the last wait [W] (Joule loss only)."""

    def _arm(self) -> tuple[np.ndarray, np.ndarray]:
        if self._tau is not None:
            return self._tau, self._qd
        d = self._data
        return d.qfrc_actuator[self._dofs], d.qvel[self._dofs]

    # -- hooks -------------------------------------------------------------
    def before_move(self, cell, ctrl_rows, suction, substeps) -> None:
        if len(self._buf) < len(ctrl_rows):
            self._buf = np.empty((max(len(ctrl_rows), 2 * len(self._buf)), 2 * self._dof))
        self._n = 0
        self._suction_on = suction > 0.5
        self._dispensing = cell.move_role == DISPENSE

    def after_step(self, cell) -> None:
        if self._n == len(self._buf):  # a move slowed by the safety function runs more steps than rows
            self._flush(cell)
        row, n = self._buf[self._n], self._dof
        tau, qd = self._arm()
        row[:n] = tau
        row[n:] = qd
        self._n += 1

    def after_move(self, cell, rows_stepped) -> None:
        self._flush(cell)

    def _flush(self, cell) -> None:
        """Book the steps recorded so far and empty the buffer."""
        n = self._n
        acc = self._op if cell.operation is not None else self._idle
        if n:
            b, dof = self._buf[:n], self._dof
            acc.drive_j += float(bus_power(b[:, :dof], b[:, dof:], self._coeff, self._regen).sum()) * self._dt
            seconds = n * self._dt
            if self._suction_on:
                acc.vacuum_s += seconds
            if self._dispensing:
                acc.dispense_s += seconds
        self._n = 0

    def on_wait(self, cell, t_from, t_to) -> None:
        seconds = t_to - t_from
        if seconds <= 0.0:
            return
        tau = np.array(self._arm()[0], dtype=float)
        hold = float(bus_power(tau[None, :], np.zeros((1, self._dof)), self._coeff, self._regen)[0])
        self.last_hold_w = hold
        acc = self._op if cell.operation is not None else self._idle
        acc.drive_j += hold * seconds
        acc.wait_s += seconds
        if self._data.ctrl[self._suction] > 0.5:
            acc.vacuum_s += seconds

    # -- results -------------------------------------------------------------
    def end_operation(self, duration_s: float) -> EnergyParts:
        """The parts of the operation that just ended (``duration_s`` [s]); starts the next."""
        parts = self._op.parts(duration_s)
        self._op = _Accumulator()
        return parts

    def take_idle(self) -> EnergyParts:
        """The parts of the waits outside any operation since the last call, and forget them."""
        parts = self._idle.parts(self._idle.wait_s)
        self._idle = _Accumulator()
        return parts


class _Accumulator:
    __slots__ = ("drive_j", "vacuum_s", "dispense_s", "wait_s")

    def __init__(self) -> None:
        self.drive_j = self.vacuum_s = self.dispense_s = self.wait_s = 0.0

    def parts(self, duration_s: float) -> EnergyParts:
        return EnergyParts(float(duration_s), self.drive_j, self.vacuum_s, self.dispense_s)
