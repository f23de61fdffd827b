"""A cell's routine as joint paths: its operations' steps, each kind a builder of moves.

The cell file's ``[[operation]]`` entries (:class:`twin.cell.spec.OperationSpec`) become
:class:`OperationPlan` s, each a list of :class:`~twin.motion.profile.JointPath` moves built
from Cartesian poses at the cell's frames, step by step:

* ``pick``: a joint-space transit above the part, a straight descent ``press_in_m`` into it,
  suction on, and a lift (retracing the descent when the part's pose jitters, so that only the
  jittered pose is solved anew each cycle); without ``descend``, suction on and the lift;
* ``place``: a transit above the frame, a straight descent, suction off (``release``) and a
  straight lift (``leave``); into the buffer, the transit's nominal time is that of the
  farthest slot, so that the cycle time does not depend on which slot is free;
* ``move``: a transit (``home``: to the home posture; after a buffer place, with the nominal
  time of the farthest slot);
* ``lift``: straight up from where the tool is;
* ``press``: straight down onto the other part at a slow speed, and a hold (role ``press``);
* ``dispense``: a transit to the bead path's start and the bead itself (role ``dispense``);
* ``insert``: a transit above the fixture, down to ``depth_m`` above the seat, the last
  ``depth_m`` slowly (role ``insert``), suction off and up;
* ``wait``: no move; the physics jumps the clock.

A pose is the tool's contact face on top of what it handles: the frame (the centre of a
resting base part) raised by the height of the part or of the assembled stack, less
``press_in_m``. Cartesian moves are solved by mink at knots 2 cm apart; transits are
joint-space moves. Nominal durations come from nominal speeds times ``MotionParams.time_scale``;
the joint limits then stretch them (:mod:`twin.motion.profile`). Every solve is memoised
on its exact inputs (the IK is deterministic), so the static moves are solved once and the
routine of a cycle costs lookups, but for the jittered pick.

A defective product leaves through :meth:`Routine.reject` (from where its operation ended: a
held product is lifted, a released one picked up again, then it is dropped at the cell's
reject frame), a lost one through :meth:`Routine.recover` (release and go home).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import mujoco
import numpy as np
import numpy.typing as npt

from twin.cell.names import buffer_slot_site, cell_names
from twin.cell.spec import BUFFER, HOME, CellSpec, OperationSpec, StepSpec
from twin.errors import TwinError
from twin.motion.ik import ArmIK
from twin.motion.params import MotionParams
from twin.motion.profile import JointPath

__all__ = ["Routine", "OperationPlan", "RECOVER", "REJECT", "DISPENSE", "PRESS", "INSERT"]

RECOVER = "recover"
"""The operation that ends a cycle whose product was lost (dropped, not seated): release, and go home."""
REJECT = "reject"
"""The operation that ends a cycle with a defective product: to the reject frame, drop it, go home."""
DISPENSE, PRESS, INSERT = "dispense", "press", "insert"
"""Roles of moves the cell's meters watch (:attr:`JointPath.role`)."""
_MEMO = 8192
"""Memoised solves and moves kept (the jittered pick adds a few a cycle)."""


@dataclass(frozen=True)
class OperationPlan:
    """One operation of a cycle: its moves, or ``wait_s`` of fixed process time."""

    spec: OperationSpec
    paths: tuple[JointPath, ...]
    wait_s: float = 0.0

    @property
    def name(self) -> str:
        return self.spec.name


@dataclass
class _State:
    """Where the tool is between steps: joint angles, TCP position, tool yaw, what it holds."""

    q: np.ndarray
    p: np.ndarray
    yaw: float
    label: str
    held: str | None = None
    released: bool = False
    """The last step released the held part where the tool now is."""
    group_aboves: tuple | None = None
    """After a place into the buffer: the joint angles above every slot (for the farthest nominal)."""


class Routine:
    """Builds the joint paths of a cell's operations (module docstring).

    Args:
        model: the compiled cell.
        params: motion parameters.
        cell: the cell file.
        ik: an IK solver for the same arm; built from the model's base site if None.
    """

    def __init__(self, model: mujoco.MjModel, params: MotionParams, cell: CellSpec, ik: ArmIK | None = None) -> None:
        self.params, self.cell = params, cell
        self.names = cell_names(cell)
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        sites = {frame: data.site(site).xpos.copy() for frame, site in self.names.frame_sites.items()}
        sites.update({f"{BUFFER}:{k}": data.site(buffer_slot_site(k)).xpos.copy() for k in range(cell.buffer.slots)})
        if cell.home:
            sites[HOME] = np.array(cell.home, dtype=float)
        self.sites = sites
        """Frame -> position (3,) [m] (a buffer slot is ``buffer:<k>``)."""
        if ik is None:
            base = data.site(self.names.base_site)
            ik = ArmIK(base.xpos.copy(), base.xmat.reshape(3, 3).copy(), cell.arm(),
                       cell.end_effector())
        self.ik = ik
        self._solves: OrderedDict = OrderedDict()
        self._moves: OrderedDict = OrderedDict()
        home = self.sites[HOME]
        self.home_q = ik.solve(home, ik.grip_yaw(home, 0.0), label="home")
        self.ops = cell.operation
        self.building = "home"
        """The operation whose moves are being built (for an IK failure's report)."""

    # -- memoised solves -------------------------------------------------------------------------
    def _memo(self, table: OrderedDict, key, build):
        found = table.get(key)
        if found is None:
            found = table[key] = build()
            if len(table) > _MEMO:
                table.popitem(last=False)
        else:
            table.move_to_end(key)
        return found

    def _solve_at(self, p: np.ndarray, part_yaw: float, label: str) -> tuple[np.ndarray, float]:
        def build():
            yaw = self.ik.grip_yaw(p, part_yaw)
            return self.ik.solve(p, yaw, label=label), yaw

        return self._memo(self._solves, (p.tobytes(), float(part_yaw), label), build)

    def _linear(self, name: str, q0: np.ndarray, p0: np.ndarray, p1: np.ndarray, yaw: float, suction: float,
                speed: float | None = None, role: str = "") -> JointPath:
        def build():
            length = float(np.linalg.norm(p1 - p0))
            n = max(2, int(np.ceil(length / 0.02)) + 1)
            knots = [q0]
            for s in np.linspace(0.0, 1.0, n)[1:]:
                knots.append(self.ik.solve(p0 + s * (p1 - p0), yaw, knots[-1], label=name))
            nominal = max(self.params.min_move_s, length / (speed or self.params.linear_speed))
            return JointPath(name, np.array(knots), nominal * self.params.time_scale, suction, role=role)

        key = (name, q0.tobytes(), p0.tobytes(), p1.tobytes(), float(yaw), suction, speed, role)
        return self._memo(self._moves, key, build)

    def _transit(self, name: str, q0: np.ndarray, q1: np.ndarray, suction: float, dist: float | None = None
                 ) -> JointPath:
        """Joint-space move; its nominal duration is for ``dist`` [rad] (default: its own
        largest joint travel)."""
        dist = float(np.abs(q1 - q0).max()) if dist is None else dist
        nominal = max(self.params.min_move_s, dist / self.params.transit_speed)
        return JointPath(name, np.array([q0, q1]), nominal * self.params.time_scale, suction)

    def _dwell(self, name: str, q: np.ndarray, suction: float, seconds: float, role: str = "") -> JointPath:
        return JointPath(name, np.array([q, q]), seconds, suction, scaled=False, role=role)

    def _up(self, p: np.ndarray) -> np.ndarray:
        return p + np.array([0.0, 0.0, self.params.clearance_m])

    # -- poses -------------------------------------------------------------------------------------
    def _label(self, frame: str) -> str:
        if frame.startswith(f"{BUFFER}:") or frame == BUFFER:
            return self.cell.labels.get(BUFFER, BUFFER)
        return self.cell.labels.get(frame, frame)

    def _height(self, part: str, stacked: tuple[str, ...]) -> float:
        """The height [m] of the top of ``part`` above its frame's point (the centre of a resting
        base part): half the part, or for the base part half of it and the parts stacked on it;
        for a part stacked on the base, the same top (it sits there)."""
        product = self.cell.product
        parts = self.cell.parts
        if part == product.base or part in stacked:
            top = parts[product.base].half_height_m
            for other in stacked:
                top = top + parts[other].size_m[2]
            return top
        return parts[part].half_height_m

    def _pose(self, frame_pos: np.ndarray, part: str, stacked: tuple[str, ...], press: float = 0.0) -> np.ndarray:
        return frame_pos + np.array([0.0, 0.0, self._height(part, stacked) - press])

    # -- steps -------------------------------------------------------------------------------------
    def _pick(self, step: StepSpec, st: _State, stacked: tuple, spawn: dict) -> list[JointPath]:
        p = self.params
        part = self.cell.parts[step.part]
        if part.jitter and step.at == part.spawn and step.part in spawn:  # where it appeared, jittered
            seat, part_yaw, jittered = np.asarray(spawn[step.part][0], float), float(spawn[step.part][1]), True
        else:
            seat, part_yaw, jittered = self.sites[step.at], 0.0, False
        grip = self._pose(seat, step.part, stacked, step.press_in_m)
        label = step.label or step.part
        if not step.descend:  # the part lies under the tool: suction on, and up
            yaw = self.ik.grip_yaw(grip, 0.0)
            lift = self._linear(f"lift from {self._label(step.at)}", st.q, grip, self._up(grip), yaw, 1.0)
            moves = [self._dwell("suction on", st.q, 1.0, p.vacuum_s), lift]
        else:
            q_above, yaw = self._solve_at(self._up(grip), part_yaw, f"above the {self._label(step.at)}")
            descend = self._linear(f"descend to {label}", q_above, self._up(grip), grip, yaw, 0.0)
            q_grip = descend.knots[-1]
            if jittered:  # the lift retraces the descent: the same IK solutions reversed
                lift = JointPath(f"lift {label}", descend.knots[::-1].copy(), descend.nominal_s, 1.0)
            else:
                lift = self._linear(f"lift {label}", q_grip, grip, self._up(grip), yaw, 1.0)
            moves = [self._transit(f"{st.label} to {self._label(step.at)}", st.q, q_above, 0.0), descend,
                     self._dwell("suction on", q_grip, 1.0, p.vacuum_s), lift]
        st.q, st.p, st.yaw, st.held, st.released = moves[-1].knots[-1], self._up(grip), yaw, step.part, False
        st.label, st.group_aboves = self._label(step.at), None
        return moves

    def _slot_aboves(self, q_from: np.ndarray, part: str, stacked: tuple) -> tuple[float, tuple]:
        """The largest joint travel [rad] from ``q_from`` to above any buffer slot, and the joint
        angles above every slot."""
        aboves, travel = [], 0.0
        for k in range(self.cell.buffer.slots):
            above = self._up(self._pose(self.sites[f"{BUFFER}:{k}"], part, stacked))
            q, _ = self._solve_at(above, 0.0, f"above buffer slot {k}")
            travel = max(travel, float(np.abs(q - q_from).max()))
            aboves.append(q)
        return travel, tuple(aboves)

    def _place(self, step: StepSpec, st: _State, stacked: tuple, slot: int | None) -> list[JointPath]:
        p = self.params
        group = step.at == BUFFER
        frame = f"{BUFFER}:{slot}" if group else step.at
        target = self._pose(self.sites[frame], step.part, stacked, step.press_in_m)
        if step.gap_m:
            target = target + np.array([0.0, 0.0, step.gap_m])
        where = f"buffer slot {slot}" if group else f"the {self._label(step.at)}"
        q_above, yaw = self._solve_at(self._up(target), 0.0, f"above {where}")
        dist, aboves = self._slot_aboves(st.q, step.part, stacked) if group else (None, None)
        into = self.cell.labels.get("slot", "slot") if group else self._label(step.at)
        name = f"lower {step.label}" if step.label else f"lower into {into}"
        down = self._linear(name, q_above, self._up(target), target, yaw, 1.0)
        moves = [self._transit(f"{st.label} to {self._label(step.at)}", st.q, q_above, 1.0, dist), down]
        q_end, p_end = down.knots[-1], target
        if step.release:
            moves.append(self._dwell("suction off", q_end, 0.0, p.vacuum_s))
            if step.leave:
                up = self._linear(f"leave {into}", q_end, target, self._up(target), yaw, 0.0)
                moves.append(up)
                q_end, p_end = up.knots[-1], self._up(target)
        st.q, st.p, st.yaw, st.label = q_end, p_end, yaw, self._label(step.at)
        st.held, st.released = (None, not step.leave) if step.release else (st.held, False)
        st.group_aboves = aboves
        return moves

    def _move(self, step: StepSpec, st: _State) -> list[JointPath]:
        suction = 1.0 if st.held else 0.0
        if step.at == HOME:
            q1 = self.home_q
        else:
            q1, _ = self._solve_at(self._up(self.sites[step.at]), 0.0, f"above the {self._label(step.at)}")
        dist = max(float(np.abs(q1 - q).max()) for q in st.group_aboves) if st.group_aboves else None
        moves = [self._transit(step.label or f"{st.label} to {self._label(step.at)}", st.q, q1, suction, dist)]
        st.q, st.label, st.group_aboves = q1, self._label(step.at), None
        if step.at == HOME:
            st.p = self.sites[HOME]
        return moves

    def _lift(self, step: StepSpec, st: _State) -> list[JointPath]:
        up = self._linear(f"lift {step.label}" if step.label else "lift", st.q, st.p, self._up(st.p), st.yaw,
                          1.0 if st.held else 0.0)
        st.q, st.p, st.group_aboves = up.knots[-1], self._up(st.p), None
        return [up]

    def _press(self, step: StepSpec, st: _State, stacked: tuple) -> list[JointPath]:
        yaw = self.ik.grip_yaw(st.p, 0.0)
        seated = self._pose(self.sites[step.at], step.part, stacked, step.depth_m)
        press = self._linear(step.label or f"press {step.part}", st.q, st.p, seated, yaw, 1.0,
                             speed=step.speed_m_s or None, role=PRESS)
        moves = [press, self._dwell("hold press", press.knots[-1], 1.0, step.hold_s, role=PRESS)]
        st.q, st.p, st.yaw, st.group_aboves = press.knots[-1], seated, yaw, None
        return moves

    def _dispense(self, step: StepSpec, st: _State, stacked: tuple) -> list[JointPath]:
        part = st.held or self.cell.product.base
        start = self._pose(self.sites[step.at], part, stacked)
        end = self._pose(self.sites[step.to], part, stacked)
        label = self._label(step.at)
        q_start, yaw = self._solve_at(start, 0.0, f"the {label} start")
        bead = self._linear(step.label or "dispense", q_start, start, end, yaw, 1.0, speed=step.speed_m_s or None,
                            role=DISPENSE)
        moves = [self._transit(f"{st.label} to {label}", st.q, q_start, 1.0), bead]
        st.q, st.p, st.yaw, st.label, st.group_aboves = bead.knots[-1], end, yaw, label, None
        return moves

    def _insert(self, step: StepSpec, st: _State, stacked: tuple) -> list[JointPath]:
        p = self.params
        seat = self._pose(self.sites[step.at], step.part, stacked)
        entry = seat + np.array([0.0, 0.0, step.depth_m])
        q_above, yaw = self._solve_at(self._up(seat), 0.0, f"above the {self._label(step.at)}")
        label = self._label(step.at)
        down = self._linear(f"lower to {label}", q_above, self._up(seat), entry, yaw, 1.0)
        insert = self._linear(step.label or f"insert into {label}", down.knots[-1], entry, seat, yaw, 1.0,
                              speed=step.speed_m_s or None, role=INSERT)
        q_rel = insert.knots[-1]
        leave = self._linear(f"leave {label}", q_rel, seat, self._up(seat), yaw, 0.0)
        moves = [self._transit(f"{st.label} to {label}", st.q, q_above, 1.0), down, insert,
                 self._dwell("suction off", q_rel, 0.0, p.vacuum_s), leave]
        st.q, st.p, st.yaw, st.label, st.held, st.released = leave.knots[-1], self._up(seat), yaw, label, None, False
        st.group_aboves = None
        return moves

    def _steps(self, op: OperationSpec, st: _State, stacked: list[str], spawn: dict, slot: int | None
               ) -> list[JointPath]:
        moves: list[JointPath] = []
        for step in op.steps:
            if step.kind == "pick":
                moves += self._pick(step, st, tuple(stacked), spawn)
            elif step.kind == "place":
                if step.part != self.cell.product.base and step.part not in stacked and self._joined(step.part):
                    stacked.append(step.part)  # the part goes onto the base: the stack's top rises
                moves += self._place(step, st, tuple(stacked), slot)
            elif step.kind == "move":
                moves += self._move(step, st)
            elif step.kind == "lift":
                moves += self._lift(step, st)
            elif step.kind == "press":
                if step.part not in stacked:
                    stacked.append(step.part)
                moves += self._press(step, st, tuple(stacked))
            elif step.kind == "dispense":
                moves += self._dispense(step, st, tuple(stacked))
            elif step.kind == "insert":
                moves += self._insert(step, st, tuple(stacked))
        return moves

    def _joined(self, part: str) -> bool:
        return any(j.part == part and j.onto == self.cell.product.base for j in self.cell.product.joins)

    # -- the cycle -------------------------------------------------------------------------------
    def _start(self) -> _State:
        return _State(self.home_q, self.sites[HOME], 0.0, self._label(HOME))

    def plans(self, spawn: dict | None = None, slot: int = 0) -> tuple[tuple[OperationPlan, ...], list]:
        """Every operation of a cycle (:class:`OperationPlan`), the last one placing into buffer
        ``slot``; ``spawn`` gives each jittered part's spawn pose, part -> (position (3,) [m],
        yaw [rad]). Also returns the tool's state after each operation (for :meth:`reject`)."""
        spawn = spawn or {}
        st, stacked = self._start(), []
        plans, states = [], []
        for op in self.ops:
            self.building = op.name
            if op.is_wait:
                plans.append(OperationPlan(op, (), self._wait_s(op)))
            else:
                plans.append(OperationPlan(op, tuple(self._steps(op, st, stacked, spawn, slot))))
            states.append((st.q.copy(), st.p.copy(), st.released, tuple(stacked)))
        return tuple(plans), states

    def _wait_s(self, op: OperationSpec) -> float:
        waits = [o for o in self.ops if o.is_wait]
        return float(self.params.waits_s[waits.index(op)])

    def warm(self) -> None:
        """Solve every static path now, so no cycle pays for it later."""
        spawn = {name: (self.sites[part.spawn], 0.0) for name, part in self.cell.parts.items() if part.spawn}
        for slot in range(self.cell.buffer.slots):
            self.plans(spawn, slot)
        _, states = self.plans(spawn, 0)
        for k, op in enumerate(self.ops[:-1]):
            if op.judge.kind != "none":
                self.reject(states[k])

    def reject(self, state: tuple) -> list[JointPath]:
        """Carry a defective product from where its operation ended (``state``, as :meth:`plans`
        gives it) to the reject frame, drop it, and go home."""
        if not self.cell.reject:
            raise TwinError(f"cell {self.cell.path} has no reject frame; give one for operations that judge")
        p = self.params
        q0, pose, released, stacked = state
        yaw = self.ik.grip_yaw(pose, 0.0)
        if released:  # released where the tool is: suction on again, and up
            where = self._label_at(pose)
            start = [self._dwell("suction on", q0, 1.0, p.vacuum_s),
                     self._linear(f"lift from {where}", q0, pose, self._up(pose), yaw, 1.0)]
        else:
            start = [self._linear("lift reject", q0, pose, self._up(pose), yaw, 1.0)]
        q_lifted = start[-1].knots[-1]
        drop = self._pose(self.sites[self.cell.reject], self.cell.product.base, stacked)
        q_drop, _ = self._solve_at(drop, 0.0, f"over the {self._label(self.cell.reject)}")
        label = self._label(self.cell.reject)
        return [
            *start,
            self._transit(f"to {label}", q_lifted, q_drop, 1.0),
            self._dwell(f"release into {label}", q_drop, 0.0, p.vacuum_s),
            self._transit(f"{label} to home", q_drop, self.home_q, 0.0),
        ]

    def _label_at(self, pose: np.ndarray) -> str:
        """The label of the frame nearest ``pose`` horizontally (a released part's frame)."""
        frame = min((f for f in self.sites if not f.startswith(f"{BUFFER}:")),
                    key=lambda f: float(np.linalg.norm(self.sites[f][:2] - pose[:2])))
        return self._label(frame)

    def recover(self, q: npt.ArrayLike) -> list[JointPath]:
        """From wherever the arm is, suction off, and home."""
        q = np.asarray(q, dtype=float)
        return [
            self._dwell("release", q, 0.0, self.params.vacuum_s),
            self._transit("return home", q, self.home_q, 0.0),
        ]
