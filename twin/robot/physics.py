"""The ``physics`` robot backend: every robot cycle runs in MuJoCo.

The arm's position servos track the timed joint paths of the routine; a cycle's
operation durations are the simulated time the physics took, including the
settling at the end of each operation. An operation ends when the arm has
settled within tolerance *and* the product is where it should be; if the
product is not (it slipped off the cup, fell, or the cap did not seat), the
cycle is scrapped: the arm releases, returns home, and the product is not
delivered. While the arm waits (the cure, or blocked by a full buffer) nothing
moves, so the clock jumps without stepping.

Parts are a fixed pool of products (housing + cap) parked on the floor. A cycle
takes a parked product, puts its housing on the infeed at a seeded, jittered
pose and its cap on the stockpile; the human station later takes products out
of the buffer and they return to the pool.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from twin.cell import names
from twin.cell.compose import CELL_XML, POOL_SIZE
from twin.cell.load import load_cell_model
from twin.errors import TwinError
from twin.motion.profile import JointPath, duration, sample
from twin.motion.routine import CAP_HALF, HOUSING_HALF, MotionParams, Routine
from twin.robot.report import CycleReport, Operation

__all__ = ["PhysicsCell", "check_speed_factor"]

_SEAT = np.array([0.0, 0.0, HOUSING_HALF + CAP_HALF[1]])
"""Cap centre relative to its housing's centre when seated [m]."""


def check_speed_factor(speed_factor: float, params: MotionParams) -> float:
    """Return ``speed_factor`` as a float, or raise TwinError if it is out of range."""
    try:
        sf = float(speed_factor)
    except (TypeError, ValueError):
        raise TwinError(f"speed factor must be a number, got {speed_factor!r}") from None
    if not (np.isfinite(sf) and params.speed_min <= sf <= params.speed_max):
        raise TwinError(
            f"speed factor {speed_factor} is out of range; use a value from "
            f"{params.speed_min} to {params.speed_max}"
        )
    return sf


class _Product:
    """Indices of one pool product in the model."""

    def __init__(self, model: mujoco.MjModel, index: int) -> None:
        prefix = names.pool_prefix(index)
        self.index = index
        self.housing_q = int(model.joint(prefix + names.HOUSING).qposadr[0])
        self.housing_v = int(model.joint(prefix + names.HOUSING).dofadr[0])
        self.cap_q = int(model.joint(prefix + names.CAP).qposadr[0])
        self.cap_v = int(model.joint(prefix + names.CAP).dofadr[0])
        self.join = int(model.equality(prefix + names.JOIN).id)


class PhysicsCell:
    """The physical robot cell: run robot cycles at a speed factor.

    Args:
        mjcf: the cell scene (default ``assets/mjcf/cell.xml``).
        params: motion parameters of the routine.
    """

    def __init__(self, mjcf: str | Path = CELL_XML, params: MotionParams | None = None) -> None:
        self.params = params or MotionParams()
        self.mjcf = Path(mjcf)
        self.model = load_cell_model(self.mjcf)
        self.data = mujoco.MjData(self.model)
        self.routine = Routine(self.model, self.params)
        self.routine.warm()
        m = self.model
        self._arm_q = np.array([m.joint(j).qposadr[0] for j in names.ARM_JOINTS])
        self._arm_v = np.array([m.joint(j).dofadr[0] for j in names.ARM_JOINTS])
        arm_act = np.array([m.actuator(a).id for a in names.ARM_ACTUATORS])
        if not np.array_equal(arm_act, np.arange(6)):
            raise TwinError("the cell's first six actuators must be the arm's servos, base to flange")
        self._suction = int(m.actuator(names.SUCTION_ACTUATOR).id)
        kp = m.actuator_gainprm[:6, 0]
        kv = -m.actuator_biasprm[:6, 2]
        # Velocity feed-forward through the position servo: ctrl = q + kv/kp * qd gives
        # force kp (q_ref - q) + kv (qd_ref - qd), so the arm tracks without lag.
        self._feedforward = kv / kp
        self._substeps = max(1, int(round(self.params.control_dt / m.opt.timestep)))
        self._tcp = int(m.site(names.TCP_SITE).id)
        self._products = [_Product(m, k) for k in range(POOL_SIZE)]
        self._seats = {k: self.routine.sites[names.buffer_slot_site(k)] for k in range(names.BUFFER_SLOTS)}
        self._human_site = self.data.site(names.HUMAN_WORK_SITE)
        self.physics_steps = 0
        self.frame_clock = None
        """A listener with ``next_t`` [s] and ``capture(cell)``: called whenever the
        clock passes ``next_t`` (the renderer samples frames at video times)."""
        self.trace: list | None = None
        """When a list, every stepped move is appended as (state, arm ctrl rows (N, 6),
        suction, substeps per row),
        so that ``twin bench`` can replay the same steps through raw ``mj_step``."""
        self.reset()

    # -- state ---------------------------------------------------------------
    def reset(self) -> None:
        """All products parked, the buffer empty, the arm at home at rest, t = 0."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[self._arm_q] = self.routine.home_q
        d.ctrl[:6] = self.routine.home_q
        d.eq_active[:] = 0
        mujoco.mj_forward(m, d)
        self._free = list(range(POOL_SIZE))
        self.slots: dict[int, int] = {}
        """Buffer slot -> pool index of the product in it."""
        self.at_human: int | None = None
        self._pending: tuple[int, list[Operation], float] | None = None
        self.current: int | None = None
        """Pool index of the product in the robot cell, if any."""
        self.physics_steps = 0

    @property
    def time_s(self) -> float:
        """The cell's clock [s]; simulated physics time plus the waits."""
        return float(self.data.time)

    def wait(self, seconds: float) -> None:
        """Hold still for ``seconds``: nothing moves, so the clock jumps."""
        fc = self.frame_clock
        if fc is not None:
            end = self.data.time + seconds
            while fc.next_t <= end:
                self.data.time = max(self.data.time, fc.next_t)
                fc.capture(self)
            self.data.time = end
        else:
            self.data.time += seconds

    # -- products ------------------------------------------------------------
    def _park(self, index: int) -> None:
        p, d = self._products[index], self.data
        d.eq_active[p.join] = 0
        self.set_product_qpos(index, self.parked_qpos(index))
        for v in (p.housing_v, p.cap_v):
            d.qvel[v : v + 6] = 0.0
        self._free.append(index)

    def _pose(self, q: int, pos: np.ndarray, yaw: float) -> None:
        d = self.data
        d.qpos[q : q + 3] = pos
        d.qpos[q + 3 : q + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]

    def _spawn(self, rng: np.random.Generator) -> tuple[int, np.ndarray, float]:
        if not self._free:
            raise TwinError(
                f"all {POOL_SIZE} pool products are in use; empty the buffer before the next cycle"
            )
        index = self._free.pop(0)
        p = self._products[index]
        jitter = self.params.jitter_m
        pos = self.routine.sites[names.INFEED_SITE] + np.array(
            [rng.uniform(-jitter, jitter), rng.uniform(-jitter, jitter), 0.0]
        )
        yaw = float(rng.uniform(-self.params.jitter_rad, self.params.jitter_rad))
        self._pose(p.housing_q, pos, yaw)
        self._pose(p.cap_q, self.routine.sites[names.STOCKPILE_SITE], 0.0)
        for v in (p.housing_v, p.cap_v):
            self.data.qvel[v : v + 6] = 0.0
        return index, pos, yaw

    def product_qpos(self, index: int) -> np.ndarray:
        """Free-joint coordinates (14,) of product ``index``: housing (7,), cap (7,)."""
        p, d = self._products[index], self.data
        return np.concatenate([d.qpos[p.housing_q : p.housing_q + 7], d.qpos[p.cap_q : p.cap_q + 7]])

    def set_product_qpos(self, index: int, qpos: np.ndarray, data: mujoco.MjData | None = None) -> None:
        """Put product ``index`` at free-joint coordinates (14,), in the cell's data or in
        another ``data`` of the same model (rendering replays)."""
        p, d = self._products[index], self.data if data is None else data
        d.qpos[p.housing_q : p.housing_q + 7] = qpos[:7]
        d.qpos[p.cap_q : p.cap_q + 7] = qpos[7:]

    def parked_qpos(self, index: int) -> np.ndarray:
        """Free-joint coordinates (14,) of product ``index`` in its parking spot."""
        p, q0 = self._products[index], self.model.qpos0
        return np.concatenate([q0[p.housing_q : p.housing_q + 7], q0[p.cap_q : p.cap_q + 7]])

    def human_qpos(self) -> np.ndarray:
        """Free-joint coordinates (14,) of a product on the human station's work spot."""
        housing = self._human_site.xpos.copy()
        unit = np.array([1.0, 0.0, 0.0, 0.0])
        return np.concatenate([housing, unit, housing + _SEAT, unit])

    def product_pose(self, index: int) -> tuple[np.ndarray, np.ndarray]:
        """World positions (3,), (3,) [m] of pool product ``index``'s housing and cap."""
        p, d = self._products[index], self.data
        return d.qpos[p.housing_q : p.housing_q + 3].copy(), d.qpos[p.cap_q : p.cap_q + 3].copy()

    def is_joined(self, index: int) -> bool:
        """The cap sits on the housing, seated within 2 mm, and the snap-fit is engaged."""
        housing, cap = self.product_pose(index)
        p = self._products[index]
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, self.data.qpos[p.housing_q + 3 : p.housing_q + 7])
        offset = rot.reshape(3, 3).T @ (cap - housing)
        return bool(self.data.eq_active[p.join]) and float(np.linalg.norm(offset - _SEAT)) < 0.002

    def _upright(self, index: int) -> bool:
        q = self.data.qpos[self._products[index].housing_q + 3 : self._products[index].housing_q + 7]
        # z axis of the housing: cos of its tilt = 1 - 2 (qx^2 + qy^2)
        return 1.0 - 2.0 * (q[1] ** 2 + q[2] ** 2) > np.cos(np.radians(5.0))

    def _housing_at(self, index: int, seat: np.ndarray, xy_tol: float) -> bool:
        housing, _ = self.product_pose(index)
        return (
            float(np.linalg.norm(housing[:2] - seat[:2])) < xy_tol
            and abs(housing[2] - seat[2]) < 0.002
            and self._upright(index)
        )

    def _cap_in_cup(self, index: int) -> bool:
        _, cap = self.product_pose(index)
        expected = self.data.site_xpos[self._tcp] - np.array([0.0, 0.0, CAP_HALF[1]])
        return float(np.linalg.norm(cap - expected)) < 0.003

    def _try_seat(self, index: int) -> bool:
        """The snap-fit: engage the join weld if the physics has seated the cap."""
        housing, cap = self.product_pose(index)
        offset = cap - housing
        seated = float(np.linalg.norm(offset[:2])) < 0.002 and abs(offset[2] - _SEAT[2]) < 0.0015
        if seated:
            self.data.eq_active[self._products[index].join] = 1
        return seated

    # -- motion --------------------------------------------------------------
    def _execute(self, paths: list[JointPath], sf: float) -> None:
        m, d, p = self.model, self.data, self.params
        ctrl = d.ctrl
        for path in paths:
            q_ref, qd_ref = sample(path, duration(path, sf, p.v_max, p.a_max), p.control_dt)
            u = q_ref + self._feedforward * qd_ref
            ctrl[self._suction] = path.suction
            if self.trace is not None:
                self._record(u, path.suction)
            fc = self.frame_clock
            for row in u:
                ctrl[:6] = row
                mujoco.mj_step(m, d, nstep=self._substeps)
                if fc is not None and d.time >= fc.next_t:
                    fc.capture(self)
            self.physics_steps += len(u) * self._substeps

    def _snapshot(self) -> np.ndarray:
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def _record(self, rows: np.ndarray, suction: float, state: np.ndarray | None = None) -> None:
        state = self._snapshot() if state is None else state
        self.trace.append((state, rows.copy(), float(suction), self._substeps))

    def _settle(self, goal: np.ndarray, pressing: bool = False) -> bool:
        """Step until the arm is within tolerance of ``goal`` and at rest. A press
        holds the arm short of its goal on purpose, so it settles on rest alone."""
        m, d, p = self.model, self.data, self.params
        d.ctrl[:6] = goal
        q_tol = np.inf if pressing else p.settle_q_tol
        state = self._snapshot() if self.trace is not None else None
        settled, chunks = False, 0
        for _ in range(int(p.settle_timeout_s / p.control_dt)):
            if (
                np.abs(d.qpos[self._arm_q] - goal).max() < q_tol
                and np.abs(d.qvel[self._arm_v]).max() < p.settle_qd_tol
            ):
                settled = True
                break
            mujoco.mj_step(m, d, nstep=self._substeps)
            chunks += 1
            if self.frame_clock is not None and d.time >= self.frame_clock.next_t:
                self.frame_clock.capture(self)
        self.physics_steps += chunks * self._substeps
        if state is not None and chunks:
            self._record(np.repeat(goal[None, :], chunks, axis=0), d.ctrl[self._suction], state)
        return settled

    def _operation(
        self, name: str, paths: list[JointPath], sf: float, check, pressing: bool = False
    ) -> tuple[Operation, str | None]:
        t0 = self.data.time
        self._execute(paths, sf)
        fault = None
        if not self._settle(paths[-1].knots[-1], pressing):
            fault = f"{name}: the arm did not settle within {self.params.settle_timeout_s} s"
        elif check is not None and (reason := check()) is not None:
            fault = f"{name}: {reason}"
        return Operation(name, float(self.data.time - t0)), fault

    # -- cycles --------------------------------------------------------------
    def _scrap(self, index: int, ops: list[Operation], sf: float, fault: str) -> CycleReport:
        t0 = self.data.time
        self._execute(self.routine.recover(self.data.qpos[self._arm_q].copy()), sf)
        self._settle(self.routine.home_q)
        self._park(index)
        self.current = None
        ops.append(Operation("recover", float(self.data.time - t0)))
        return CycleReport(sf, tuple(ops), delivered=False, scrapped=True, slot=None, fault=fault)

    def begin_cycle(self, speed_factor: float, rng: np.random.Generator) -> CycleReport | None:
        """Run a cycle up to its place step (pick, join, glue, cure).

        Returns a scrapped report if the product was lost on the way, else None:
        the product waits at the cure station for :meth:`finish_cycle`.
        """
        sf = check_speed_factor(speed_factor, self.params)
        if self._pending is not None:
            raise TwinError("a cycle is already waiting to place its product; call finish_cycle first")
        index, pos, yaw = self._spawn(rng)
        self.current = index
        r, s = self.routine, self.routine.sites
        jig, cure = s[names.JIG_SITE], s[names.CURE_SITE]
        steps = [
            ("pick_upstream", r.pick_upstream(pos, yaw),
             lambda: None if self._housing_at(index, jig, 0.003) else "the housing is not in the jig"),
            ("pick_component", r.pick_component(),
             lambda: None if self._cap_in_cup(index) else "the cap slipped off the cup"),
            ("join", r.join(),
             lambda: None if self._try_seat(index) else "the cap did not seat on the housing"),
            ("glue", r.glue(),
             lambda: None if self._housing_at(index, cure, 0.010) and self.is_joined(index)
             else "the product did not arrive joined on the cure plate"),
        ]
        ops: list[Operation] = []
        for name, paths, check in steps:
            op, fault = self._operation(name, paths, sf, check, pressing=name == "join")
            ops.append(op)
            if fault:
                return self._scrap(index, ops, sf, fault)
        t0 = self.data.time
        self.wait(self.params.cure_s)
        ops.append(Operation("cure", float(self.data.time - t0)))
        self._pending = (index, ops, sf)
        return None

    def finish_cycle(self, slot: int) -> CycleReport:
        """Place the waiting product into buffer ``slot`` and return the whole cycle."""
        if self._pending is None:
            raise TwinError("no cycle is waiting to place; call begin_cycle first")
        if slot in self.slots or not 0 <= slot < names.BUFFER_SLOTS:
            raise TwinError(f"buffer slot {slot} is not a free slot (0-{names.BUFFER_SLOTS - 1})")
        index, ops, sf = self._pending
        self._pending = None
        seat = self._seats[slot]

        def in_slot() -> str | None:
            if self._housing_at(index, seat, 0.010) and self.is_joined(index):
                return None
            return f"the product did not arrive joined in buffer slot {slot}"

        op, fault = self._operation("place", self.routine.place(slot), sf, in_slot)
        ops.append(op)
        if fault:
            return self._scrap(index, ops, sf, fault)
        self.slots[slot] = index
        self.current = None
        return CycleReport(sf, tuple(ops), delivered=True, scrapped=False, slot=slot)

    def run_cycle(self, speed_factor: float, rng: np.random.Generator, slot: int) -> CycleReport:
        """One whole robot cycle into buffer ``slot``."""
        scrapped = self.begin_cycle(speed_factor, rng)
        return scrapped if scrapped is not None else self.finish_cycle(slot)

    def take_from_buffer(self, slot: int) -> None:
        """The human takes the product in ``slot`` to the manual station."""
        index = self.slots.pop(slot)
        if self.at_human is not None:
            self._park(self.at_human)
        p = self._products[index]
        self.set_product_qpos(index, self.human_qpos())
        for v in (p.housing_v, p.cap_v):
            self.data.qvel[v : v + 6] = 0.0
        self.at_human = index

    def human_done(self) -> None:
        """The human finished the product at the station; it leaves the cell."""
        if self.at_human is not None:
            self._park(self.at_human)
            self.at_human = None

    def clear_buffer(self) -> None:
        """Remove every product from the buffer (no human in the loop)."""
        for slot in list(self.slots):
            self._park(self.slots.pop(slot))
