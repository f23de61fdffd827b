"""Episode videos, pass 1: record the physics episode of the line at video times.

The line runs on the physics backend. A :class:`FrameClock` listens on the physics cell
and keeps the state (qpos) each time the clock passes a frame time (``fps`` frames per
video second, ``speedup`` sim seconds per video second), so frames come from simulation
time, not from physics steps; during the cure or a blocked wait the clock jumps and the
held state is kept for every frame in the jump. The clock's
:class:`twin.render.bead.BeadTrail` keeps the housing's pose at every control step of a
glue bead, and each frame notes the bead it shows. A :class:`RecordingBackend` logs when
each product reaches a slot, is taken by the operator and is finished. The
:class:`Recording` then poses any frame (:meth:`Recording.apply`): the products where the
line says they are at that instant (the physics applies a take only at its next robot
call), the operator for that instant (:class:`twin.human.motion.OperatorMotion`, one
:class:`~twin.human.motion.HumanCycle` per take) with the product it works on: in its
slot during the reach, in the hand while taken and put, at the station during the work,
on the outfeed during the return. Pass 2 is :mod:`twin.render.composite`.
"""

from __future__ import annotations

import bisect
import math
import numbers
import sys
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from twin.cell import names
from twin.config import TwinConfig
from twin.control.registry import make_controller
from twin.errors import TwinError
from twin.human.calendar import Calendar
from twin.human.motion import HumanCycle, OperatorMotion
from twin.line.sim import Line
from twin.progress import bar
from twin.render.bead import BeadTrail, draw_bead
from twin.render.hud import HudState
from twin.robot.backends import PhysicsBackend, cycle_table, forwarded
from twin.robot.listeners import StepListener
from twin.robot.quality import DEFECT_CLASSES

__all__ = ["FrameClock", "RecordingBackend", "Recording", "record", "check_clip", "check_fps",
           "MAX_VIDEO_S", "MAX_SPEEDUP", "MAX_FPS", "MAX_FRAMES", "MAX_LINE_DAYS", "PREROLL_RATE",
           "PREROLL_NOTICE_S"]

MAX_VIDEO_S = 3600.0
"""Longest clip [s of video]: an hour."""
MAX_SPEEDUP = 3600.0
"""Largest ``speedup`` [sim s per video s]: an hour of line time per video second."""
MAX_FPS = 120
"""Highest frame rate [frames per video s]."""
MAX_FRAMES = 108_000
"""Most frames in one clip (an hour at 30 fps; each frame's physics state, ~1.4 kB, is kept in memory)."""
MAX_LINE_DAYS = 1
"""The clip must end within this many working days of line time (``Calendar.day_s``, 86400 s
by default): the physics backend simulates from line time 0 to the clip's end, at about
:data:`PREROLL_RATE` line seconds per wall second, i.e. 10-15 min of wall time per working day."""
PREROLL_RATE = 100.0
"""Line seconds the physics backend simulates per wall second, to estimate the pre-roll: the line's
real-time factor, measured at 108x (static policy) and 143x (feedback) over 2 h of line time on
a 16-core x86 machine; the low end is used so the estimate is not optimistic."""
PREROLL_NOTICE_S = 600.0
"""A clip starting later than this line time [s] gets a one-line notice of its pre-roll on stderr."""


def _real(value, flag: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise TwinError(f"{flag} must be a finite number, got {value!r}")
    return float(value)


def check_fps(fps) -> int:
    if isinstance(fps, bool) or not isinstance(fps, numbers.Integral) or not 1 <= fps <= MAX_FPS:
        raise TwinError(f"--fps must be a whole number of frames per second from 1 to {MAX_FPS}, got {fps!r}")
    return int(fps)


def check_clip(seconds: float, fps: int, speedup: float, start_s: float, day_s: float) -> int:
    """The number of frames of a clip, once its numbers are known to be usable.

    ``seconds`` of video (finite, > 0, at most :data:`MAX_VIDEO_S`) at ``fps``
    frames per second (a whole number 1..:data:`MAX_FPS`; at most :data:`MAX_FRAMES`
    frames in all), ``speedup`` sim seconds per video second (finite, > 0, at most
    :data:`MAX_SPEEDUP`), starting at line time ``start_s`` [s] (finite, >= 0) and
    ending within :data:`MAX_LINE_DAYS` working day of ``day_s`` [s] (``Calendar.day_s``:
    the physics simulates from line time 0 to the clip's end, 10-15 min of wall time per day).

    Raises:
        TwinError: one line naming the flag (``--seconds``, ``--fps``, ``--speedup``,
            ``--start``) and the allowed range.
    """
    seconds, speedup, start_s = _real(seconds, "--seconds"), _real(speedup, "--speedup"), _real(start_s, "--start")
    fps = check_fps(fps)
    if not 0 < seconds <= MAX_VIDEO_S:
        raise TwinError(f"--seconds is the video length [s]: more than 0 and at most {MAX_VIDEO_S:g}, got {seconds:g}")
    if not 0 < speedup <= MAX_SPEEDUP:
        raise TwinError(f"--speedup is sim seconds per video second: more than 0 and at most {MAX_SPEEDUP:g}, "
                        f"got {speedup:g}")
    limit_s = MAX_LINE_DAYS * day_s
    if not 0 <= start_s < limit_s:
        raise TwinError(f"--start is the line time [s] where the clip starts: at least 0 and less than "
                        f"{limit_s:g} ({_days_text()}; the physics runs from line time 0 to the clip), "
                        f"got {start_s:g}")
    n = int(round(seconds * fps))
    if n < 1:
        raise TwinError(f"--seconds {seconds:g} at --fps {fps} gives no frame; ask for at least one")
    if n > MAX_FRAMES:
        raise TwinError(f"--seconds {seconds:g} at --fps {fps} gives {n} frames, more than {MAX_FRAMES} (an hour "
                        "at 30 fps); ask for fewer --seconds or a lower --fps")
    end_s = start_s + n * speedup / fps
    if end_s > limit_s:
        raise TwinError(f"--start {start_s:g} + --seconds {seconds:g} x --speedup {speedup:g} ends at line time "
                        f"{end_s:g} s, past {_days_text()} ({limit_s:g} s; the physics runs from line time 0 "
                        "to the clip's end); ask for a smaller --start, --seconds or --speedup")
    return n


def _days_text() -> str:
    return f"{MAX_LINE_DAYS:g} working day" + ("" if MAX_LINE_DAYS == 1 else "s")


def _preroll_notice(start_s: float) -> None:
    """One line on stderr before a long pre-roll (``start_s`` > :data:`PREROLL_NOTICE_S`); none under ``--quiet``."""
    from twin.progress import enabled

    if not enabled():
        return
    minutes = max(1, round(start_s / PREROLL_RATE / 60.0))
    print(f"twin: rendering from line time {start_s:g} s: about {minutes} min of physics to get there "
          f"(at ~{PREROLL_RATE:g}x real time)", file=sys.stderr, flush=True)


class FrameClock(StepListener):
    """Keeps the physics state at each of ``n`` frame times ``t0 + k dt`` [s]: a
    listener on the physics cell (``cell.add_listener(clock)``) that keeps the
    qpos after each control step that passes a frame time, and the held qpos for
    every frame time a wait jumps over.

    With a ``bead`` trail (:class:`twin.render.bead.BeadTrail` of the same cell)
    it also records the glue beads, and :attr:`beads` notes per frame the bead
    it shows: (trace number, samples laid so far), or None.
    """

    def __init__(self, t0: float, dt: float, n: int, bead: BeadTrail | None = None) -> None:
        self.times = t0 + dt * np.arange(n)
        self.n = n
        self.k = 0
        self.next_t = float(self.times[0]) if n else math.inf
        self.states: list[np.ndarray] = []
        self.bead = bead
        self.beads: list[tuple[int, int] | None] = []

    @property
    def done(self) -> bool:
        return self.k >= self.n

    def before_move(self, cell, ctrl_rows, suction, substeps) -> None:
        if self.bead is not None:
            self.bead.before_move(cell, len(ctrl_rows))

    def after_step(self, cell) -> None:
        if self.bead is not None:
            self.bead.after_step(cell)
        if cell.data.time >= self.next_t:
            self._keep(cell, cell.data.time, cell.data.qpos)

    def after_move(self, cell, rows_stepped) -> None:
        if self.bead is not None:
            self.bead.after_move(cell)

    def on_wait(self, cell, t_from: float, t_to: float) -> None:
        t = t_from
        while self.next_t <= t_to:
            t = max(t, self.next_t)
            self._keep(cell, t, cell.data.qpos)

    def after_operation(self, cell, name, duration_s, fault) -> None:
        if self.bead is not None:
            self.bead.after_operation(cell, name)

    def _keep(self, cell, t: float, qpos: np.ndarray) -> None:
        """Keep ``qpos`` (and the bead shown) for every frame time up to ``t`` [s] not kept yet."""
        if self.k >= self.n or t < self.next_t - 1e-9:
            return
        shown = self.bead.showing(cell) if self.bead is not None else None
        while self.k < self.n and t >= self.next_t - 1e-9:
            self.states.append(qpos.copy())
            self.beads.append(shown)
            self.k += 1
            self.next_t = float(self.times[self.k]) if self.k < self.n else math.inf


class RecordingBackend:
    """The physics backend, logging where each pool product is, and when: ``slot``
    (payload: its coordinates there), ``human`` (the take; payload: (the slot it came
    from, the work's eq. 4 time [s] or None)), ``robot`` and ``parked``. Anything else
    (``human_feed`` and ``human_wait`` included) is the inner backend's."""

    def __init__(self, inner: PhysicsBackend) -> None:
        self.inner, self.cell = inner, inner.cell
        self.name = inner.name
        self.log: list[tuple] = []  # (t, seq, kind, pool index, payload)
        self.speeds: list[tuple[float, float]] = []

    def __getattr__(self, name: str):
        # Only for what is not defined here: the inner backend's other methods and fields.
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def _add(self, t: float, kind: str, index: int | None, payload=None) -> None:
        if index is not None:
            self.log.append((t, len(self.log), kind, index, payload))

    def reset(self) -> None:
        self.inner.reset()

    def expected_cycle_time(self, sf: float) -> float:
        return self.inner.expected_cycle_time(sf)

    @property
    def window_edge_sf(self) -> float:
        return self.inner.window_edge_sf

    def begin(self, t: float, sf: float, rng):
        out = self.inner.begin(t, sf, rng)
        self.speeds.append((t, sf))
        self._add(t, "robot", self.cell.current)
        return out

    def place(self, t: float, slot: int):
        index = self.cell.current
        phase = self.inner.place(t, slot)
        if not phase.scrapped:
            placed = self.cell.slots[slot]
            self._add(t + phase.duration_s, "slot", placed, self.cell.product_qpos(placed))
        else:
            self._add(t + phase.duration_s, "parked", index)
        return phase

    # AttributeError (hasattr False) where the inner backend has none
    human_feed = forwarded("inner", "human_feed")
    human_wait = forwarded("inner", "human_wait")

    def take(self, t: float, slot: int, work_s: float | None = None) -> None:
        index = self.cell.slots.get(slot)
        if work_s is None:
            self.inner.take(t, slot)
        else:
            self.inner.take(t, slot, work_s)
        self._add(t, "human", index, (slot, work_s))

    def human_done(self, t: float) -> None:
        index = self.cell.at_human
        self.inner.human_done(t)
        self._add(t, "parked", index)


@dataclass
class Recording:
    """One recorded episode, ready to compose."""

    cfg: TwinConfig
    backend: RecordingBackend
    line: Line
    clock: FrameClock
    title: str
    physics_wall_s: float
    _timelines: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        per_index: dict[int, list] = {}
        for entry in sorted(self.backend.log, key=lambda e: (e[0], e[1])):
            per_index.setdefault(entry[3], []).append(entry)
        self._timelines = {i: ([e[0] for e in ev], ev) for i, ev in per_index.items()}
        self.operator = self._operator_cycles()
        """The operator's motion over the clip: one cycle per take (:meth:`human_cycles`)."""
        cell = self.backend.cell
        station = cell.human_qpos()
        # Each further part of the assembled product (the cap on the housing) from the base part,
        # in the base's frame; none for a product of one part (the machine-tending blank).
        self._seats = [station[k:k + 3] - station[0:3] for k in range(7, len(station), 7)]
        self._speed_t = [t for t, _ in self.backend.speeds]
        robot = sorted((r for r in self.line.trace if r.station == "robot"), key=lambda r: r.t_end_s)
        human = sorted((r for r in self.line.trace if r.station == "human"), key=lambda r: r.t_end_s)
        self._robot_end = [r.t_end_s for r in robot]
        self._robot = robot
        self._robot_idle = np.cumsum([0.0] + [r.idle_before_s for r in robot])
        # What the line booked per robot cycle, summed up to each cycle's end.
        self._energy = np.cumsum([0.0] + [r.energy_j if r.energy_j != "" else 0.0 for r in robot])
        self._scrapped = np.cumsum([0] + [r.product_id == "" for r in robot])
        self._defects = np.zeros((len(robot) + 1, len(DEFECT_CLASSES)), dtype=int)
        for k, r in enumerate(robot):
            for d in filter(None, r.defects.split(";")):
                if d in DEFECT_CLASSES:
                    self._defects[k + 1, DEFECT_CLASSES.index(d)] += 1
        self._defects = np.cumsum(self._defects, axis=0)
        self._human_end = [r.t_end_s for r in human]
        self._human = human
        self._human_idle = np.cumsum([0.0] + [r.idle_before_s for r in human])
        self._human_start = sorted(r.t_start_s for r in human)
        self._human_by_start = sorted(human, key=lambda r: r.t_start_s)

    def human_cycles(self) -> list[tuple[HumanCycle, np.ndarray | None]]:
        """The operator's cycles of the recording, in time order: per take logged, its
        :class:`~twin.human.motion.HumanCycle` (from the take t_take for the work's eq. 4
        time the line gave the take, else up to the line's done t_done: the same
        t_done - t_take; the slot site's position; the pool index) and the product's
        coordinates (7 n_parts,) in its slot (None if its placing was not logged)."""
        model = self.backend.cell.model
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        cycles = []
        for index, (times, events) in self._timelines.items():
            for j, (t_take, _seq, kind, _index, payload) in enumerate(events):
                if kind != "human" or payload is None:
                    continue
                slot, ct = payload
                if ct is None:  # a line that does not say: up to its done, if that is logged
                    ct = times[j + 1] - t_take if j + 1 < len(events) else None
                if ct is None or ct <= 0.0:
                    continue
                in_slot = next((e[4] for e in reversed(events[:j]) if e[2] == "slot"), None)
                pos = data.site(names.buffer_slot_site(slot)).xpos.copy()
                cycles.append((HumanCycle(t_take, float(ct), pos, index), in_slot))
        cycles.sort(key=lambda c: c[0].t0)
        return cycles

    def _operator_cycles(self) -> OperatorMotion:
        """The operator's motion: with a safety mode on, the physics' own (its cycles are the
        takes logged, and it gave way to the arm where it did); else rebuilt from the log."""
        cell = self.backend.cell
        own = cell.operator
        operator = own
        if own is None:
            human = cell.cell.human
            operator = OperatorMotion(cell.model, self.cfg.human.motion, cell.names.site(human.work),
                                      cell.names.site(human.outfeed))
        self._in_slot = {}
        for cycle, in_slot in self.human_cycles():
            if own is None:
                operator.schedule(cycle)
            self._in_slot[(cycle.product, cycle.t0)] = in_slot
        return operator

    def _held_qpos(self, base: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """Free-joint coordinates (7 n_parts,) of a product whose base part's centre is at
        ``base`` (3,) [m], turned ``quat`` (4,), with its other parts assembled on it."""
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, quat)
        parts = [base, quat]
        for seat in self._seats:
            parts += [base + rot.reshape(3, 3) @ seat, quat]
        return np.concatenate(parts)

    def apply(self, k: int, data: mujoco.MjData) -> tuple[int, float | None]:
        """Load frame ``k``'s state into ``data``: products placed as the line has them, the
        operator posed at the frame's time (its mocap bodies) and the product it works on
        where its hand or the station has it.

        Returns (products in the buffer, the operator's progress 0..1 or None if starved).
        """
        t = float(self.clock.times[k])
        data.qpos[:] = self.clock.states[k]
        cell = self.backend.cell
        in_buffer = 0
        for index, (times, events) in self._timelines.items():
            j = bisect.bisect_right(times, t) - 1
            if j < 0:
                continue
            kind, payload = events[j][2], events[j][4]
            if kind == "slot":
                cell.set_product_qpos(index, payload, data)
                in_buffer += 1
            elif kind == "human":
                cell.set_product_qpos(index, cell.human_qpos(), data)
            elif kind == "parked":
                cell.set_product_qpos(index, cell.parked_qpos(index), data)
        product, housing = self.operator.apply(data, t)
        if product is not None:
            in_slot = self._in_slot.get((product, self.operator.cycle_at(t).t0))
            if housing is None:  # the reach: still in its slot
                if in_slot is not None:
                    cell.set_product_qpos(product, in_slot, data)
            else:
                quat = in_slot[3:7] if in_slot is not None else np.array([1.0, 0.0, 0.0, 0.0])
                cell.set_product_qpos(product, self._held_qpos(housing, quat), data)
        j = bisect.bisect_right(self._human_start, t) - 1
        progress = None
        if j >= 0:
            row = self._human_by_start[j]
            if t < row.t_end_s:
                progress = (t - row.t_start_s) / max(row.t_end_s - row.t_start_s, 1e-9)
        return in_buffer, progress

    def hud(self, k: int, buffer: int, calendar: Calendar) -> HudState:
        """The HUD of frame ``k``: the line's state at its time, energy and defects of the
        robot cycles booked (ended) by then."""
        t = float(self.clock.times[k])
        shift = calendar.at(t)
        i = bisect.bisect_right(self._speed_t, t) - 1
        sf = self.backend.speeds[i][1] if i >= 0 else self.cfg.robot.initial_speed
        r = bisect.bisect_right(self._robot_end, t)
        h = bisect.bisect_right(self._human_end, t)
        return HudState(
            t=t, weekday=shift.weekday_name, shift=shift.shift_name, operator=shift.operator_id,
            speed_factor=sf, robot_ct=self._robot[r - 1].cycle_time_s if r else None,
            human_ct=self._human[h - 1].cycle_time_s if h else None, buffer=buffer,
            capacity=self.cfg.line.buffer_capacity, robot_idle=float(self._robot_idle[r]),
            human_idle=float(self._human_idle[h]), title=self.title, energy_j=float(self._energy[r]),
            defects=tuple((c, int(n)) for c, n in zip(DEFECT_CLASSES, self._defects[r]) if n),
            scrapped=int(self._scrapped[r]), safety=self.safety_mode, wall_s=calendar.wall_clock_s(t),
            day=shift.day,
        )

    @property
    def safety_mode(self) -> str:
        """The config's ``safety.mode`` (``off`` for a config without one)."""
        return str(getattr(getattr(self.cfg, "safety", None), "mode", "off"))

    def bead_overlay(self, k: int, data: mujoco.MjData):
        """A function that adds frame ``k``'s glue bead to a scene (:func:`twin.render.bead.draw_bead`,
        on the housing where ``data`` has it), or None when the frame shows no bead."""
        shown = self.clock.beads[k] if k < len(self.clock.beads) else None
        if shown is None or self.clock.bead is None:
            return None
        trace = self.clock.bead.trace(shown[0])
        return lambda scene: draw_bead(scene, data, trace, shown[1])


def record(cfg: TwinConfig, policy: str, seconds: float, fps: int, speedup: float, seed: int,
           start_s: float = 0.0) -> Recording:
    """Pass 1: run the line on the physics backend and keep the frame states.

    ``seconds`` [s of video] at ``fps`` [1/s], ``speedup`` [sim s per video s],
    from line time ``start_s`` [s]; the bounds are :func:`check_clip`'s (at most an
    hour of video, 120 fps, speedup 3600, ending within one working day of line time,
    ``Calendar.day_s``, because the physics runs from line time 0 to the clip's end).
    A start later than :data:`PREROLL_NOTICE_S` prints one line on stderr with the
    estimated pre-roll (at :data:`PREROLL_RATE`) and shows its progress through
    :func:`twin.progress.bar` on a terminal.

    Raises:
        TwinError: a number out of range (naming its flag), or the run ended first.
    """
    calendar = Calendar(cfg.line)
    n = check_clip(seconds, fps, speedup, start_s, calendar.day_s)
    table = cycle_table(cfg)
    backend = RecordingBackend(PhysicsBackend(cfg, table=table))
    controller = make_controller(policy, cfg, table)
    span = start_s + n * speedup / fps
    days = max(1, math.ceil(span / calendar.day_s))
    line = Line(cfg, backend, np.random.default_rng(seed), days=days)
    clock = FrameClock(start_s, speedup / fps, n, bead=BeadTrail(backend.cell))
    backend.cell.add_listener(clock)
    t0 = time.perf_counter()
    try:
        if start_s > PREROLL_NOTICE_S:
            _preroll_notice(start_s)
            with bar(math.ceil(start_s), "pre-roll", unit="line s") as pbar:
                shown = 0
                while clock.k == 0 and not line.done and line.t_robot < start_s:
                    line.step(controller(line.observe()))
                    now = int(min(line.t_robot, start_s))
                    if now > shown:
                        pbar.update(now - shown)
                        shown = now
        while not clock.done and not line.done:
            line.step(controller(line.observe()))
    finally:
        backend.cell.remove_listener(clock)
    if not clock.done:
        raise TwinError("the run ended before the clip did; ask for fewer --seconds or a smaller --speedup")
    title = f"{getattr(controller, 'name', policy)}".split("/")[-1]
    return Recording(cfg, backend, line, clock, title, time.perf_counter() - t0)

