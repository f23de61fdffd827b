"""The operator's body: where the kinematic human is at any instant of its cycles.

The operator in the MJCF is a set of mocap bodies (``assets/mjcf/workcell``):
the legs, the upper body (torso and head, pivoting forward about the hips)
and, per side, an upper arm and a forearm with its hand. Each segment's frame sits at its proximal joint with its capsule
along local +z, so a pose is a position and a rotation of +z onto the segment.

One human cycle of eq. 4 time ``ct`` [s], starting at the take ``t0`` [s], runs
through five phases, each lasting its share of ``ct`` (``human.motion`` in the
config, :class:`~twin.config.HumanMotion`), so a tired operator moves slower:

1. ``reach``: the right hand goes from rest to the oldest product's buffer
   slot; the operator steps to the table's edge and bends over it;
2. ``take``: the product follows the hand back to the work spot; the operator straightens up;
3. ``work``: both hands at the work spot;
4. ``put``: the right hand carries the finished product to the outfeed;
5. ``return``: the right hand goes back to rest.

Between cycles (starved) the operator waits at rest. Every move between two
poses follows the minimum-jerk profile.

**Giving way to the arm.** A cycle runs on its own motion clock, normally the
line's clock less its take ``t0``. The physics may make the operator give way
during a reach (:meth:`OperatorMotion.withdraw`): the clock then runs backwards,
so the operator retraces its reach back to rest, waits there, and starts the
reach again when told (:meth:`OperatorMotion.resume`). The seconds this costs
(:meth:`OperatorMotion.wait_s`) push the rest of the cycle later. The elbows come from planar two-link
inverse kinematics, the elbow pointing down and out.

:class:`OperatorMotion` turns a schedule of cycles into mocap poses
(:meth:`OperatorMotion.apply`) and the held product's position
(:meth:`OperatorMotion.held_product`); it is pure geometry, the same for the
renderer and the physics.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from twin.config import HumanMotion

if TYPE_CHECKING:
    import mujoco

__all__ = ["OperatorMotion", "HumanCycle", "PHASES", "BODY", "TORSO", "SEGMENTS", "UPPER_ARM_M", "FOREARM_M",
           "HAND_M", "elbow"]

PHASES = ("reach", "take", "work", "put", "return")
"""The phases of a human cycle, in order (their shares: ``human.motion``)."""
BODY = "operator_body"
"""The mocap body of the legs (it steps, it does not turn)."""
TORSO = "operator_torso"
"""The mocap body of torso and head; its frame is at the hips."""
SEGMENTS = ("operator_upper_arm_l", "operator_forearm_l", "operator_upper_arm_r", "operator_forearm_r")
"""The arm segments' mocap bodies, left then right, upper arm then forearm."""
UPPER_ARM_M, FOREARM_M, HAND_M = 0.30, 0.28, 0.03
"""Segment lengths [m]: shoulder to elbow, elbow to wrist, wrist to the hand's centre."""
_HIP = np.array([0.0, 0.0, 0.9])
"""The torso's frame (the hips) above the legs' frame [m]."""
_SHOULDERS = np.array([[-0.2, 0.0, 0.5], [0.2, 0.0, 0.5]])
"""Shoulders in the torso's frame [m]."""
_HIP_F, _SHOULDERS_F = tuple(_HIP.tolist()), tuple(tuple(x) for x in _SHOULDERS.tolist())
_STEP_M = 0.15
"""How far the operator steps towards the buffer to reach into it [m] (to the table's edge)."""
_BEND_RAD = np.radians(70.0)
"""How far the upper body pitches forward over the table at the deepest of a reach."""
_WORK_BEND_RAD = np.radians(25.0)
"""The upper body's forward pitch while standing at the station (at rest and at work)."""
_GRIP_M = 0.06
"""The hand's centre above a held product's housing centre [m] (on its cap)."""
REACH_WINDOWS, PUT_WINDOWS = 24, 8
"""Equal stretches of a cycle's reach and take, and of its put and return, each with its own
envelope (:meth:`OperatorMotion.envelope`); the work is one more, and the rest between
cycles another. More stretches, tighter boxes, more safety checks settled without posing
the operator."""


_POSE_SAMPLES = 1024
"""Samples of each move's minimum-jerk progress in its pose table (:meth:`OperatorMotion.apply`)."""
POSE_TABLE_ERROR_M = 2e-5
"""The most [m] by which a tabled pose's segments stand from the inverse kinematics' (tested)."""
_QUATS, _HELD = 18, 38
"""Where a pose table's row holds the rotations, and the held product's centre."""
_MOVE_TABLES: dict = {}
"""(phase, slot or None, the cell's geometry) -> (rows, slopes) of :meth:`OperatorMotion._moves`."""


@dataclass(frozen=True)
class HumanCycle:
    """One cycle of the operator: taken at ``t0`` [s], ``ct`` [s] long, from buffer
    slot position ``slot_pos`` (3,) [m] (the housing's centre), product ``product``."""

    t0: float
    ct: float
    slot_pos: np.ndarray
    product: int


def _min_jerk(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def _add(a, b) -> tuple[float, float, float]:
    return a[0] + b[0], a[1] + b[1], a[2] + b[2]


def _scale(k: float, a) -> tuple[float, float, float]:
    return k * a[0], k * a[1], k * a[2]


_LEAN = (0.0, 0.3, 0.0)
"""How far the left hand moves forward to steady the body on the table in a reach [m]."""
_DOWN = (0.0, 0.0, -_GRIP_M)


def _quat_z_to(v) -> tuple[float, float, float, float]:
    """Unit quaternion (w, x, y, z) rotating +z onto the direction ``v`` (3,)."""
    x, y, z = float(v[0]), float(v[1]), float(v[2])
    n = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / n, y / n, z / n
    w = 1.0 + z
    if w < 1e-9:  # pointing straight down: half a turn about x
        return 0.0, 1.0, 0.0, 0.0
    m = math.sqrt(w * w + y * y + x * x)
    return w / m, -y / m, x / m, 0.0


def _elbow(sx: float, sy: float, sz: float, tx: float, ty: float, tz: float,
           outward: float) -> tuple[float, float, float, float, float, float]:
    """:func:`elbow` on plain floats (it runs at every safety check while the operator
    moves): (elbow x, y, z, wrist x, y, z) [m]."""
    dx, dy, dz = tx - sx, ty - sy, tz - sz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    reach = UPPER_ARM_M + FOREARM_M - 1e-6
    if dist > reach:
        k = reach / dist
        dx, dy, dz, dist = dx * k, dy * k, dz * k, reach
    dist = max(dist, abs(UPPER_ARM_M - FOREARM_M) + 1e-6)
    ux, uy, uz = dx / dist, dy / dist, dz / dist
    hx, hz = 0.35 * outward, -1.0
    dot = hx * ux + hz * uz
    nx, ny, nz = hx - dot * ux, -dot * uy, hz - dot * uz
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    if norm > 1e-9:
        nx, ny, nz = nx / norm, ny / norm, nz / norm
    else:
        nx, ny, nz = 0.0, 0.0, -1.0
    cos_a = (UPPER_ARM_M ** 2 + dist ** 2 - FOREARM_M ** 2) / (2.0 * UPPER_ARM_M * dist)
    sin_a = math.sqrt(max(0.0, 1.0 - cos_a * cos_a))
    a, b = UPPER_ARM_M * cos_a, UPPER_ARM_M * sin_a
    return (sx + a * ux + b * nx, sy + a * uy + b * ny, sz + a * uz + b * nz, sx + dx, sy + dy, sz + dz)


def elbow(shoulder: np.ndarray, wrist: np.ndarray, outward: float) -> tuple[np.ndarray, np.ndarray]:
    """Planar two-link IK: (elbow (3,), wrist (3,) [m]) for a wrist target, the
    elbow down and ``outward`` (-1 left, +1 right) in x; a target out of reach is
    pulled in to the arm's length."""
    out = _elbow(*map(float, shoulder), *map(float, wrist), outward)
    return np.array(out[:3]), np.array(out[3:])


class OperatorMotion:
    """The operator's pose over time from a schedule of cycles.

    Args:
        model: the compiled cell (its operator mocap bodies, the work spot's and the
            outfeed's sites).
        motion: the phase shares.
        work_site: the site of the manual station's work spot (the cell file's ``human.work``).
        outfeed_site: the site where a finished product is put (``human.outfeed``).
    """

    def __init__(self, model: "mujoco.MjModel", motion: HumanMotion, work_site: str = "human_work",
                 outfeed_site: str = "outfeed") -> None:
        import mujoco

        self.motion = motion
        self._shares = np.asarray(motion.phase_ends)
        self._phase_ends = list(motion.phase_ends)
        """Where each phase ends, as a share of the cycle (floats, for :meth:`_phase`)."""
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        self._mocap = {}
        for name in (BODY, TORSO, *SEGMENTS):
            body = model.body(name)
            self._mocap[name] = int(model.body_mocapid[body.id])
        self.rest_body = model.body_pos[model.body(BODY).id].copy()
        self._sites = (work_site, outfeed_site)
        self.work_spot = data.site(work_site).xpos.copy()
        self.outfeed = data.site(outfeed_site).xpos.copy()
        toward = np.array([0.0, 1.0, 0.0])
        self._step = _STEP_M * toward
        self._rest_hands = self.work_spot + np.array([[-0.16, -0.12, 0.12], [0.16, -0.12, 0.12]])
        self._work_hands = self.work_spot + np.array([[-0.07, -0.02, _GRIP_M], [0.07, -0.02, _GRIP_M]])
        self._rest_body_f = tuple(self.rest_body.tolist())
        self._step_f = tuple(self._step.tolist())
        self._rest_hands_f = tuple(tuple(h) for h in self._rest_hands.tolist())
        self._work_hands_f = tuple(tuple(h) for h in self._work_hands.tolist())
        self._work_spot_f = tuple(self.work_spot.tolist())
        self._outfeed_f = tuple(self.outfeed.tolist())
        self._out_f = _add(self._outfeed_f, (0.0, 0.0, _GRIP_M))
        self._geometry = (self._rest_body_f, self._step_f, self._rest_hands_f, self._work_hands_f,
                          self._work_spot_f, self._outfeed_f)
        """What the poses depend on besides the phase, the progress and the slot."""
        ids = [self._mocap[name] for name in (BODY, TORSO, *SEGMENTS)]
        consecutive = ids == list(range(ids[0], ids[0] + len(ids)))
        self._mocap_rows = slice(ids[0], ids[-1] + 1) if consecutive else ids
        self._quat_rows = slice(ids[1], ids[-1] + 1) if consecutive else ids[1:]
        take, work = float(self._shares[1]), float(self._shares[2])
        self._stretch_edges = [*np.linspace(0.0, take, REACH_WINDOWS + 1).tolist(),
                               *np.linspace(work, 1.0, PUT_WINDOWS + 1).tolist()]
        """The cycle shares [0, 1] at which the :meth:`stretch_at` stretches begin and end."""
        self._cycles: list[HumanCycle] = []
        self._starts: list[float] = []
        self._clocks: list[list[tuple[float, float, int]]] = []
        """Per cycle, its motion clock as segments (from [s], motion seconds then, rate -1/0/+1)."""

    # -- the schedule ----------------------------------------------------------
    def schedule(self, cycle: HumanCycle) -> None:
        """Add a cycle; cycles come in time order and do not overlap."""
        if self._starts and cycle.t0 < self._starts[-1]:
            raise ValueError("human cycles must be scheduled in time order")
        self._cycles.append(cycle)
        self._starts.append(cycle.t0)
        self._clocks.append([(cycle.t0, 0.0, 1)])

    def clear(self) -> None:
        """Forget every scheduled cycle (the operator at rest)."""
        self._cycles.clear()
        self._starts.clear()
        self._clocks.clear()

    @property
    def cycles(self) -> tuple[HumanCycle, ...]:
        """The scheduled cycles, in time order."""
        return tuple(self._cycles)

    def _motion_s(self, k: int, t: float) -> float:
        """Cycle ``k``'s motion clock at ``t`` [s]: the seconds of its own timeline done."""
        segments = self._clocks[k]
        j = len(segments) - 1
        while j > 0 and segments[j][0] > t:
            j -= 1
        t_from, m, rate = segments[j]
        return max(0.0, m + rate * (t - t_from))

    def _end(self, k: int) -> float:
        """When cycle ``k`` ends [s] (inf while it waits or withdraws: not yet known)."""
        t_from, m, rate = self._clocks[k][-1]
        return t_from + self._cycles[k].ct - m if rate == 1 else float("inf")

    def _index_at(self, t: float) -> int | None:
        k = bisect.bisect_right(self._starts, t) - 1
        return k if k >= 0 and t < self._end(k) else None

    def cycle_at(self, t: float) -> HumanCycle | None:
        """The cycle running at ``t`` [s], if any."""
        k = self._index_at(t)
        return None if k is None else self._cycles[k]

    def _phase(self, k: int, t: float) -> tuple[str, float]:
        x = self._motion_s(k, t) / self._cycles[k].ct
        ends = self._phase_ends
        i = min(bisect.bisect_right(ends, x), len(PHASES) - 1)
        lo = ends[i - 1] if i else 0.0
        hi = ends[i]
        return PHASES[i], (x - lo) / (hi - lo) if hi > lo else 1.0

    def phase_at(self, t: float) -> tuple[str, float] | None:
        """(phase, progress 0..1 within it) at ``t`` [s], or None at rest."""
        k = self._index_at(t)
        return None if k is None else self._phase(k, t)

    # -- giving way to the arm ------------------------------------------------------
    def _set_rate(self, t: float, rate: int) -> None:
        k = self._index_at(t)
        if k is None:
            raise ValueError(f"no operator cycle runs at t = {t:.3f} s")
        segments = self._clocks[k]
        if t < segments[-1][0]:
            raise ValueError("the operator's motion clock is changed in time order")
        if segments[-1][2] != rate:
            segments.append((t, self._motion_s(k, t), rate))

    def withdraw(self, t: float) -> None:
        """From ``t`` [s] the operator gives way: it retraces its motion back to rest
        (the motion clock runs backwards) and waits there until :meth:`resume`."""
        self._set_rate(t, -1)

    def resume(self, t: float) -> None:
        """From ``t`` [s] the operator's motion goes on forwards."""
        self._set_rate(t, 1)

    def withdrawn(self, t: float) -> bool:
        """Whether the operator, giving way at ``t`` [s], has retraced its cycle back to rest."""
        k = self._index_at(t)
        return k is not None and self._clocks[k][-1][2] != 1 and self._motion_s(k, t) <= 0.0

    def giving_way(self, t: float) -> bool:
        """Whether the operator is withdrawing or waiting for the arm at ``t`` [s]."""
        k = self._index_at(t)
        return k is not None and self._clocks[k][-1][2] != 1

    def lost_s(self, k: int, t: float) -> float:
        """Seconds cycle ``k`` (in schedule order) has lost giving way to the arm by ``t`` [s]."""
        c, end = self._cycles[k], self._end(k)
        if t >= end:
            return end - c.t0 - c.ct
        return max(0.0, (t - c.t0) - self._motion_s(k, t))

    def wait_s(self, t: float) -> tuple[float, float] | None:
        """(take ``t0`` [s] of the cycle running at ``t``, the seconds it has lost giving way
        by then), or None at rest."""
        k = self._index_at(t)
        return None if k is None else (self._cycles[k].t0, self.lost_s(k, t))

    # -- envelopes ---------------------------------------------------------------
    def stretch_at(self, t: float) -> tuple[object, float] | None:
        """The stretch of the operator's motion under way at ``t`` [s], as scheduled at
        ``t``, and until when [s] it lasts: ("rest", the next scheduled take or inf) between
        cycles, else (key, its end) for one of :data:`STRETCHES` of the running cycle (the key
        is (the slot position as a tuple, or None where the stretch does not depend on the slot,
        the stretch's index)), or None while the operator gives way (its pose then turns on
        when the arm leaves). Only a cycle scheduled later, or a withdrawal (in a reach), can
        end a stretch earlier. :meth:`envelope` gives each key's boxes."""
        k = self._index_at(t)
        if k is None:
            j = bisect.bisect_right(self._starts, t)
            return "rest", self._starts[j] if j < len(self._starts) else math.inf
        if self._clocks[k][-1][2] != 1:
            return None
        c = self._cycles[k]
        done = self._motion_s(k, t)
        i = min(max(bisect.bisect_right(self._stretch_edges, done / c.ct) - 1, 0), len(self._stretch_edges) - 2)
        key = (tuple(c.slot_pos.tolist()) if i < REACH_WINDOWS else None, i)
        return key, t + (self._stretch_edges[i + 1] * c.ct - done)

    def envelope(self, model, geoms, key, samples: int = 40) -> tuple[np.ndarray, np.ndarray]:
        """Per geom of ``geoms`` (ids of the operator's geoms, G of them), a world box (low,
        high, each (G, 3) [m]) that holds all of that geom throughout the stretch ``key`` of
        :meth:`stretch_at`: its poses depend on the share of the cycle done and, in a reach or
        take, on the slot, not on the cycle time, so they are sampled at ``samples`` instants
        of the stretch of one cycle. Each sample's box is the geom's own bounding box
        (``geom_aabb``) turned into the world, and the union is padded by the largest move of
        any box face between two samples, and by 1 mm."""
        import mujoco

        if key == "rest":
            slot_pos, instants = np.zeros(3), [-1.0]
        else:
            slot, i = key
            slot_pos = np.zeros(3) if slot is None else np.array(slot, dtype=float)
            instants = np.linspace(self._stretch_edges[i], self._stretch_edges[i + 1], samples).tolist()
        probe = OperatorMotion(model, self.motion, *self._sites)
        probe.schedule(HumanCycle(0.0, 1.0, slot_pos, -1))
        data = mujoco.MjData(model)
        geoms = np.asarray(geoms, dtype=int)
        local_centre, local_half = model.geom_aabb[geoms, :3], model.geom_aabb[geoms, 3:]
        boxes = []
        for t in instants:
            probe.apply(data, t)
            mujoco.mj_kinematics(model, data)
            rot = data.geom_xmat[geoms].reshape(-1, 3, 3)
            centre = data.geom_xpos[geoms] + np.einsum("gij,gj->gi", rot, local_centre)
            half = np.einsum("gij,gj->gi", np.abs(rot), local_half)
            boxes.append(np.concatenate([centre - half, centre + half], axis=1))
        path = np.array(boxes)  # (samples, G, 6)
        pad = (float(np.abs(np.diff(path, axis=0)).max()) if len(path) > 1 else 0.0) + 1e-3
        return path[:, :, :3].min(axis=0) - pad, path[:, :, 3:].max(axis=0) + pad

    # -- poses -------------------------------------------------------------------
    def targets(self, t: float) -> tuple[np.ndarray, float, np.ndarray, int | None, np.ndarray | None]:
        """(legs' position (3,) [m], the upper body's forward pitch [rad], hand centres
        (2, 3) left and right [m], the product held or on the station, if any, and its
        housing's centre (3,)) at ``t`` [s]."""
        body, bend, left, right, product, held = self._pose(t)
        return np.array(body), bend, np.array([left, right]), product, None if held is None else np.array(held)

    def _pose(self, t: float):
        """:meth:`targets` on plain float tuples: (legs, bend, left hand, right hand, product,
        held or None)."""
        k = self._index_at(t)
        if k is None:
            body, (left, right) = self._rest_body_f, self._rest_hands_f
            return body, _WORK_BEND_RAD, left, right, None, None
        c = self._cycles[k]
        phase, u = self._phase(k, t)
        body, bend, left, right, held = self._pose_in(phase, _min_jerk(u), c.slot_pos)
        return body, bend, left, right, c.product, held

    def _pose_in(self, phase: str, s: float, slot_pos: np.ndarray):
        """(legs, bend, left hand, right hand, held or None) in ``phase`` at ``s`` of the
        way through its minimum-jerk move, the slot's housing at ``slot_pos`` (3,) [m]."""
        body, (left, right) = self._rest_body_f, self._rest_hands_f
        r = 1 - s
        x, y, z = slot_pos.tolist()
        grip = (x, y, z + _GRIP_M)
        work_l, work_r = self._work_hands_f
        held, bend = None, _WORK_BEND_RAD
        if phase == "reach":
            body = _add(body, _scale(s, self._step_f))
            bend = _WORK_BEND_RAD + s * (_BEND_RAD - _WORK_BEND_RAD)
            right = _add(_scale(r, right), _scale(s, grip))
            left = _add(left, _scale(s, _LEAN))
        elif phase == "take":
            body = _add(body, _scale(r, self._step_f))
            bend = _WORK_BEND_RAD + r * (_BEND_RAD - _WORK_BEND_RAD)
            right = _add(_scale(r, grip), _scale(s, work_r))
            left = _add(_scale(r, _add(left, _LEAN)), _scale(s, work_l))
            held = _add(right, _DOWN)
        elif phase == "work":
            left, right, held = work_l, work_r, self._work_spot_f
        elif phase == "put":
            left = _add(_scale(r, work_l), _scale(s, left))
            right = _add(_scale(r, work_r), _scale(s, self._out_f))
            held = _add(right, _DOWN)
        else:  # return
            right = _add(_scale(r, self._out_f), _scale(s, right))
            held = self._outfeed_f
        return body, bend, left, right, held

    @staticmethod
    def shoulders(body: np.ndarray, bend: float) -> np.ndarray:
        """Both shoulders (2, 3) [m] for the legs at ``body`` and the upper body pitched ``bend`` [rad]."""
        c, s = math.cos(bend), math.sin(bend)
        hx, hy, hz = float(body[0]) + _HIP[0], float(body[1]) + _HIP[1], float(body[2]) + _HIP[2]
        return np.array([[hx + x, hy + z * s, hz + z * c] for x, _, z in _SHOULDERS.tolist()])

    def still_until(self, t: float) -> float:
        """Until when [s] the pose at ``t`` stays as it is: the end of a rest (the next
        scheduled cycle, or forever) or of a work phase; ``t`` itself while moving."""
        k = self._index_at(t)
        if k is None:
            k = bisect.bisect_right(self._starts, t)
            return self._starts[k] if k < len(self._starts) else float("inf")
        c = self._cycles[k]
        if self._clocks[k][-1][2] != 1:
            return t
        m = self._motion_s(k, t)
        lo, hi = self._shares[1] * c.ct, self._shares[2] * c.ct  # the work phase
        return t + (hi - m) if lo <= m < hi else t

    def apply(self, data, t: float) -> tuple[int | None, np.ndarray | None]:
        """Write the operator's pose at ``t`` [s] into ``data``'s mocap bodies; returns
        (the product held or on the station, its housing's centre (3,)) or (None, None).
        Call ``mj_kinematics`` or a step afterwards for the geoms to follow.

        In a move (a reach, take, put or return) the pose comes from :meth:`_moves`' table
        of that move, linear between its samples (within :data:`POSE_TABLE_ERROR_M` of the
        inverse kinematics; the rotations, linear too, are a hair off unit length, and MuJoCo
        normalises mocap rotations); at rest and at work, from the kinematics themselves."""
        k = self._index_at(t)
        if k is not None:
            phase, u = self._phase(k, t)
            if phase != "work":
                c = self._cycles[k]
                rows, slopes = self._moves(phase, c.slot_pos)
                x = _min_jerk(u) * _POSE_SAMPLES
                i = min(int(x), _POSE_SAMPLES - 1)
                row = rows[i] + (x - i) * slopes[i]
                data.mocap_pos[self._mocap_rows] = row[:_QUATS].reshape(-1, 3)
                data.mocap_quat[self._quat_rows] = row[_QUATS:_HELD].reshape(-1, 4)
                return c.product, None if phase == "reach" else row[_HELD:]
        body, bend, left, right, product, held = self._pose(t)
        positions, quats = self._segments(body, bend, left, right)
        data.mocap_pos[self._mocap_rows] = positions
        data.mocap_quat[self._quat_rows] = quats
        return product, None if held is None else np.array(held)

    def _segments(self, body, bend: float, left, right) -> tuple[list, list]:
        """The mocap bodies' positions (legs, torso, then per side upper arm and forearm) and
        rotations (all but the legs') [m, unit (w, x, y, z)] of a pose (:meth:`_pose`): the
        shoulders from the torso's pitch, the elbows by inverse kinematics."""
        torso = _add(body, _HIP_F)
        positions, quats = [body, torso], [(float(np.cos(bend / 2)), float(-np.sin(bend / 2)), 0.0, 0.0)]
        c, s = math.cos(bend), math.sin(bend)
        hx, hy, hz = torso
        for (x, _, z), (tx, ty, tz), outward in zip(_SHOULDERS_F, (left, right), (-1.0, 1.0)):
            sx, sy, sz = hx + x, hy + z * s, hz + z * c
            # the hand's centre lies HAND_M beyond the wrist along the forearm: aim the wrist short of it
            ex, ey, ez, wx, wy, wz = _elbow(sx, sy, sz, tx, ty, tz, outward)
            fx, fy, fz = wx - ex, wy - ey, wz - ez
            k = HAND_M / math.sqrt(fx * fx + fy * fy + fz * fz)
            ex, ey, ez, wx, wy, wz = _elbow(sx, sy, sz, tx - k * fx, ty - k * fy, tz - k * fz, outward)
            positions += [(sx, sy, sz), (ex, ey, ez)]
            quats += [_quat_z_to((ex - sx, ey - sy, ez - sz)), _quat_z_to((wx - ex, wy - ey, wz - ez))]
        return positions, quats

    def _moves(self, phase: str, slot_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The table of a move: the mocap poses and the held product's centre (rows of
        positions (18), rotations (20) and held (3; nan in a reach)) at :data:`_POSE_SAMPLES`
        + 1 even steps of its minimum-jerk progress, and the differences between successive
        rows. Built on first use and shared by every :class:`OperatorMotion` on the same cell."""
        slot = tuple(slot_pos.tolist()) if phase in ("reach", "take") else None
        key = (phase, slot, self._geometry)
        found = _MOVE_TABLES.get(key)
        if found is None:
            if len(_MOVE_TABLES) > 256:  # cells of many geometries in one process
                _MOVE_TABLES.clear()
            where = np.zeros(3) if slot is None else np.asarray(slot, dtype=float)
            table = []
            for s in np.linspace(0.0, 1.0, _POSE_SAMPLES + 1).tolist():
                body, bend, left, right, held = self._pose_in(phase, s, where)
                positions, quats = self._segments(body, bend, left, right)
                table.append([*(x for p in positions for x in p), *(x for q in quats for x in q),
                              *((math.nan,) * 3 if held is None else held)])
            rows = np.array(table)
            found = _MOVE_TABLES[key] = (rows, np.diff(rows, axis=0))
        return found
