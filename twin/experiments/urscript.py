"""``twin export urscript``: the cell's routine as the URScript program a UR controller runs.

The program is what the twin timed at one speed factor, move for move
(:class:`twin.motion.routine.Routine`, timed by :func:`twin.motion.profile.duration`):

* a joint-space transit becomes ``movej`` to its end joint angles, a Cartesian move (an
  approach, a lift, a press, the bead, an insert) ``movel`` to its end pose, in the robot's
  Base frame (UR's: DH frame 0 turned half a turn about z), the tool's TCP set with
  ``set_tcp`` to the cup's contact face;
* each move's ``t`` is the twin's duration of it at that SF, so the controller takes the same
  time; its ``a`` and ``v`` are those of the trapezoid of that duration with ramps of a third
  (v = 1.5 L / T, a = 4.5 L / T^2, L the move's length in m or its largest joint travel in rad).
  The twin's own profile is minimum jerk, whose peak speed is 15/8 L / T: a UR arm that honours
  ``t`` moves on a trapezoid of the same length and duration;
* the suction is the tool's digital output 0 (``set_tool_digital_out``, an assumption about the
  wiring), on or off where the twin switches it, each followed by the twin's vacuum dwell
  (``sleep``); a press's hold and every wait operation (a cure, a machine's cycle) are ``sleep``
  of their fixed seconds;
* one function per buffer slot runs the whole routine into that slot; the program fills the
  buffer once, slot after slot.

Not exported: the safety function (speed and separation monitoring, or the reduced mode near
the operator), which the robot's safety controller runs from its own configuration, and the
physics' checks (a part on the cup, seated, in its slot), which a real cell reads from its
sensors. :func:`parse_urscript` reads a written program back (tests/test_urscript.py).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import mujoco
import numpy as np

from twin.cell.spec import CellSpec
from twin.motion.params import MotionParams

__all__ = ["export_urscript", "parse_urscript", "UrMove", "TOOL_OUTPUT"]

TOOL_OUTPUT = 0
"""The tool's digital output that switches the vacuum [A]: UR tool I/O output 0."""


@dataclass(frozen=True)
class UrMove:
    """One ``movej``/``movel`` of a program: its target (joint angles (n,) [rad], or a pose
    (x, y, z, rx, ry, rz) [m, rad] in the Base frame), a [rad/s^2 or m/s^2], v [rad/s or m/s], t [s]."""

    kind: str
    target: tuple[float, ...]
    a: float
    v: float
    t: float
    name: str = ""


def _rotvec(r: np.ndarray) -> np.ndarray:
    """The rotation vector (3,) [rad] of a rotation matrix (3, 3)."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.ascontiguousarray(r).ravel())
    w, xyz = quat[0], quat[1:]
    s = float(np.linalg.norm(xyz))
    if s < 1e-12:
        return np.zeros(3)
    angle = 2.0 * math.atan2(s, w)
    if angle > math.pi:  # the shorter way round
        angle -= 2.0 * math.pi
    return xyz / s * angle


class _Frames:
    """The cell's Base frame and the TCP's pose in it for any joint angles."""

    def __init__(self, model: mujoco.MjModel, names) -> None:
        self.model, self.data = model, mujoco.MjData(model)
        self._q = np.array([model.joint(j).qposadr[0] for j in names.arm_joints])
        mujoco.mj_kinematics(model, self.data)
        base = self.data.site(names.base_site)
        half_turn = np.diag([-1.0, -1.0, 1.0])
        self.base_pos = base.xpos.copy()
        self.base_rot = base.xmat.reshape(3, 3) @ half_turn  # UR's Base frame in the world
        self._tcp, self._flange = names.tcp_site, names.flange_site

    def tcp_pose(self, q: np.ndarray) -> np.ndarray:
        """(x, y, z, rx, ry, rz) [m, rad] of the TCP in the Base frame at joint angles ``q``."""
        d = self.data
        d.qpos[self._q] = q
        mujoco.mj_kinematics(self.model, d)
        site = d.site(self._tcp)
        p = self.base_rot.T @ (site.xpos - self.base_pos)
        r = self.base_rot.T @ site.xmat.reshape(3, 3)
        return np.concatenate([p, _rotvec(r)])

    def tool_offset(self) -> np.ndarray:
        """(x, y, z, rx, ry, rz) of the TCP in the flange's frame (``set_tcp``)."""
        d = self.data
        f, t = d.site(self._flange), d.site(self._tcp)
        rf = f.xmat.reshape(3, 3)
        return np.concatenate([rf.T @ (t.xpos - f.xpos), _rotvec(rf.T @ t.xmat.reshape(3, 3))])


def _num(x: float) -> str:
    return f"{float(x):.6f}"


def _move(path, sf: float, params: MotionParams, frames: _Frames) -> UrMove:
    from twin.motion.profile import duration

    total = duration(path, sf, params.v_max, params.a_max)
    end = path.knots[-1]
    if len(path.knots) == 2:  # a joint-space transit
        length = float(np.abs(path.knots[1] - path.knots[0]).max())
        kind, target = "movej", tuple(float(x) for x in end)
    else:  # a Cartesian move: its knots are IK solutions along a straight line
        a, b = frames.tcp_pose(path.knots[0]), frames.tcp_pose(end)
        length = float(np.linalg.norm(b[:3] - a[:3]))
        kind, target = "movel", tuple(float(x) for x in b)
    v = 1.5 * length / total if total > 0 else 0.0
    acc = 4.5 * length / total ** 2 if total > 0 else 0.0
    return UrMove(kind, target, acc, v, total, path.name)


def export_urscript(cell: CellSpec, sf: float, params: MotionParams | None = None) -> str:
    """The URScript program of ``cell``'s routine at speed factor ``sf`` (module docstring)."""
    from twin.cell.compose import cell_model
    from twin.cell.names import cell_names
    from twin.motion.params import check_speed_factor
    from twin.motion.routine import Routine

    params = params or MotionParams.of(cell)
    sf = check_speed_factor(sf, params)
    model = cell_model(cell)
    names = cell_names(cell)
    routine = Routine(model, params, cell)
    frames = _Frames(model, names)
    spawn = {name: (routine.sites[part.spawn], 0.0) for name, part in cell.parts.items() if part.spawn}
    lines = [
        f"# The twin's routine of the cell {cell.name} at SF {sf:g}, as a UR controller runs it.",
        "# Written by `twin export urscript`; the moves' t are the twin's durations of them (twin/experiments/urscript.py).",
        "# Not exported: the safety function (the robot's safety controller runs SSM or its reduced mode)",
        "# and the physics' checks (part on the cup, seated, in its slot), which a real cell reads from sensors.",
        f"def twin_{re.sub(r'[^A-Za-z0-9]', '_', cell.name)}():",
        f"  set_tcp(p[{', '.join(_num(x) for x in frames.tool_offset())}])",
        f"  movej([{', '.join(_num(x) for x in routine.home_q)}], a=1.0, v=0.5)  # to home first",
    ]
    for slot in range(cell.buffer.slots):
        plans, _ = routine.plans(spawn, slot)
        lines.append(f"  # -- cycle {slot + 1}: into buffer slot {slot} --")
        suction = 0.0
        for plan in plans:
            lines.append(f"  # {plan.name}")
            if plan.spec.is_wait:
                lines.append(f"  sleep({_num(plan.wait_s)})  # {plan.name}: a fixed process time, not scaled by SF")
                continue
            for path in plan.paths:
                if path.suction != suction:
                    lines.append(f"  set_tool_digital_out({TOOL_OUTPUT}, {'True' if path.suction > 0.5 else 'False'})")
                    suction = path.suction
                if not path.scaled:  # a dwell: the vacuum building up or releasing, a press held
                    lines.append(f"  sleep({_num(path.nominal_s)})  # {path.name}")
                    continue
                m = _move(path, sf, params, frames)
                target = (f"[{', '.join(_num(x) for x in m.target)}]" if m.kind == "movej"
                          else f"p[{', '.join(_num(x) for x in m.target)}]")
                lines.append(f"  {m.kind}({target}, a={_num(m.a)}, v={_num(m.v)}, t={_num(m.t)})  # {m.name}")
    lines += ["end", "", f"twin_{re.sub(r'[^A-Za-z0-9]', '_', cell.name)}()", ""]
    return "\n".join(lines)


_MOVE = re.compile(r"^\s*(movej|movel)\((p?)\[([^\]]*)\],\s*a=([-0-9.e]+),\s*v=([-0-9.e]+),\s*t=([-0-9.e]+)\)\s*#\s*(.*)$")
_SLEEP = re.compile(r"^\s*sleep\(([-0-9.e]+)\)")
_OUT = re.compile(r"^\s*set_tool_digital_out\((\d+),\s*(True|False)\)")


def parse_urscript(text: str) -> list[tuple]:
    """The program's steps in order: ``("movej"|"movel", UrMove)``, ``("sleep", seconds)``,
    ``("out", output, on)``; the initial move to home and ``set_tcp`` aside."""
    out: list[tuple] = []
    for line in text.splitlines():
        if (m := _MOVE.match(line)) is not None:
            kind, _, target, a, v, t, name = m.groups()
            out.append((kind, UrMove(kind, tuple(float(x) for x in target.split(",")), float(a), float(v), float(t),
                                     name.strip())))
        elif (m := _SLEEP.match(line)) is not None:
            out.append(("sleep", float(m.group(1))))
        elif (m := _OUT.match(line)) is not None:
            out.append(("out", int(m.group(1)), m.group(2) == "True"))
    return out
