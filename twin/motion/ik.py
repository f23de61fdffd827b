"""Differential IK for the arm's tool centre point with mink.

The IK runs on an arm-only model (the cell's arm from the catalogue with its tool,
base at the origin) rather than on the whole cell: the cell has dozens of free
bodies whose degrees of freedom the IK must not touch, and a QP of the arm's joints
alone is an order of magnitude faster. Targets are given in world coordinates and
mapped into the base frame with the mount pose read from the cell model. Nothing
here assumes six joints: the arm's joint count is the catalogue entry's.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np
import numpy.typing as npt

from twin.cell.catalogue import RobotSpec, ToolSpec
from twin.cell.compose import attach_arm_and_gripper
from twin.errors import TwinError

__all__ = ["ArmIK", "tool_down_rotation"]


def tool_down_rotation(yaw: float) -> np.ndarray:
    """Rotation (3, 3) of a tool pointing straight down (-z world), turned by ``yaw`` [rad]."""
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    rx_pi = np.diag([1.0, -1.0, -1.0])
    return rz @ rx_pi


def _arm_model(robot: RobotSpec, tool: ToolSpec) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_string("<mujoco><worldbody><site name='mount'/></worldbody></mujoco>")
    attach_arm_and_gripper(spec, "mount", robot, tool)
    return spec.compile()


class ArmIK:
    """Solve joint angles (n,) [rad] that put the TCP at a world pose.

    Args:
        base_pos: world position (3,) [m] of the arm's base site in the cell.
        base_rot: world rotation (3, 3) of the arm's base site in the cell.
        robot: the arm (its joints, home posture).
        tool: the tool (its TCP site).
    """

    POSITION_TOL = 1e-4
    """[m]; 0.1 mm, far below the 4 mm jig clearance."""
    ROTATION_TOL = 1e-3
    """[rad]; 0.06 deg."""

    def __init__(
        self,
        base_pos: npt.ArrayLike,
        base_rot: npt.ArrayLike,
        robot: RobotSpec,
        tool: ToolSpec,
        max_iterations: int = 200,
    ) -> None:
        self.model = _arm_model(robot, tool)
        self.robot, self.tcp_site = robot, tool.prefix + tool.tcp_site
        self.HOME = np.array(robot.home_rad)
        """The home posture (n,) [rad] (the catalogue's; UR's: elbow up, tool down, facing UR's Base +x)."""
        self._base_pos = np.asarray(base_pos, dtype=float)
        self._base_rot = np.asarray(base_rot, dtype=float).reshape(3, 3)
        self._config = mink.Configuration(self.model)
        self._task = mink.FrameTask(
            frame_name=self.tcp_site,
            frame_type="site",
            position_cost=1.0,
            orientation_cost=0.5,
            lm_damping=1e-3,
        )
        self._posture = mink.PostureTask(self.model, cost=1e-3)
        self._limits = [mink.ConfigurationLimit(self.model)]
        self._max_iterations = max_iterations
        self._joint_qpos = np.array(
            [self.model.joint(j).qposadr[0] for j in robot.joints], dtype=int
        )
        data = self._scratch = mujoco.MjData(self.model)
        data.qpos[self._joint_qpos] = self.HOME
        mujoco.mj_kinematics(self.model, data)
        tcp = data.site(self.tcp_site).xpos
        self._home_azimuth = float(np.arctan2(-tcp[1], -tcp[0]))

    def aimed_seed(self, position: npt.ArrayLike) -> np.ndarray:
        """The home posture (n,) [rad] with the base turned to face world ``position``.

        Seeding every IK solve from a posture that faces its target keeps all
        solutions on the elbow-up, wrist-down branch, so that joint-space moves
        between them are short and never swing through a wrist flip.
        """
        p_base = self._base_rot.T @ (np.asarray(position, dtype=float) - self._base_pos)
        seed = self.HOME.copy()
        # At home the TCP lies at UR-frame azimuth ~0.26 rad (the 0.133 m wrist offset).
        seed[0] = np.arctan2(-p_base[1], -p_base[0]) - self._home_azimuth
        seed[0] = (seed[0] + np.pi) % (2 * np.pi) - np.pi
        return seed

    def natural_yaw(self, position: npt.ArrayLike) -> float:
        """World yaw [rad] of the tool's x axis at :meth:`aimed_seed` for ``position``.

        A square part can be gripped at its yaw plus any quarter turn; choosing the
        one nearest this yaw keeps ``wrist_3`` within a quarter turn of its seed.
        """
        data = self._scratch
        data.qpos[self._joint_qpos] = self.aimed_seed(position)
        mujoco.mj_kinematics(self.model, data)
        x_axis = self._base_rot @ data.site(self.tcp_site).xmat.reshape(3, 3)[:, 0]
        return float(np.arctan2(x_axis[1], x_axis[0]))

    def grip_yaw(self, position: npt.ArrayLike, part_yaw: float) -> float:
        """Tool yaw [rad] for a square part of yaw ``part_yaw`` [rad] at ``position``:
        ``part_yaw`` plus the quarter turn nearest :meth:`natural_yaw`."""
        natural = self.natural_yaw(position)
        quarter = np.pi / 2
        k = np.round((natural - part_yaw) / quarter)
        return float(part_yaw + k * quarter)

    def solve(
        self,
        position: npt.ArrayLike,
        yaw: float,
        seed: npt.ArrayLike | None = None,
        label: str = "target",
    ) -> np.ndarray:
        """Joint angles (n,) [rad] putting the TCP at world ``position`` (3,) [m],
        tool down and turned by ``yaw`` [rad], starting from ``seed`` (n,) [rad]
        (default: :meth:`aimed_seed`).

        Raises:
            TwinError: if the pose is out of reach of the arm.
        """
        q, residual = self.solve_nearest(position, yaw, seed)
        if residual is None:
            return q
        raise TwinError(
            f"IK could not reach {label} at {np.round(position, 4).tolist()} m "
            f"(residual {residual * 1000:.1f} mm); move the fixture within "
            f"the arm's reach (about {self.robot.reach_m:g} m from the shoulder) in the cell file"
        )

    def solve_nearest(self, position: npt.ArrayLike, yaw: float, seed: npt.ArrayLike | None = None
                      ) -> tuple[np.ndarray, float | None]:
        """(joint angles (n,) [rad], None) as :meth:`solve` gives them, or, where the pose is out
        of reach, (the nearest the solver came, its position residual [m])."""
        p_base = self._base_rot.T @ (np.asarray(position, dtype=float) - self._base_pos)
        r_base = self._base_rot.T @ tool_down_rotation(yaw)
        target = mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(r_base), p_base)
        self._task.set_target(target)
        if seed is None:
            seed = self.aimed_seed(position)
        q = np.zeros(self.model.nq)
        q[self._joint_qpos] = np.asarray(seed, dtype=float)
        self._config.update(q)
        self._posture.set_target(q)
        dt = 0.2
        for _ in range(self._max_iterations):
            err = self._task.compute_error(self._config)
            if np.linalg.norm(err[:3]) < self.POSITION_TOL and np.linalg.norm(err[3:]) < self.ROTATION_TOL:
                return self._config.q[self._joint_qpos].copy(), None
            vel = mink.solve_ik(
                self._config, [self._task, self._posture], dt, solver="daqp",
                damping=1e-6, limits=self._limits,
            )
            self._config.integrate_inplace(vel, dt)
        err = self._task.compute_error(self._config)
        return self._config.q[self._joint_qpos].copy(), float(max(np.linalg.norm(err[:3]), 1e-4))
