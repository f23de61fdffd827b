"""Episode videos: the physics episode of the line, sampled at video times, with a HUD.

Two passes:

1. **Record.** The line runs on the physics backend. A :class:`FrameClock`
   listens on the physics cell and keeps the state (qpos) each time the clock
   passes a frame time (``fps`` frames per video second, ``speedup`` sim seconds
   per video second), so frames come from simulation time, not from physics
   steps; during the cure or a blocked wait the clock jumps and the held state
   is kept for every frame in the jump. A :class:`RecordingBackend` logs when
   each product reaches a slot, is taken by the operator and is finished.
2. **Compose.** Each frame's state is restored, the products in the buffer and
   at the manual station are put where the line says they are at that instant
   (the physics applies a take only at its next robot call), the scene is
   rendered, the HUD and the operator's progress bar are drawn, and the frame
   goes to the H.264 encoder.
"""

from __future__ import annotations

import bisect
import math
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from twin.cell import names
from twin.config import TwinConfig
from twin.control.factory import make_controller
from twin.errors import TwinError
from twin.human.calendar import Calendar
from twin.line.sim import Line
from twin.render.hud import HudState, draw_hud, draw_progress
from twin.render.renderer import VIDEO, OffscreenRenderer, project
from twin.render.video import Mp4Writer
from twin.robot.backends import PhysicsBackend

__all__ = ["FrameClock", "RecordingBackend", "Recording", "record", "render_video"]


class FrameClock:
    """Keeps the physics state at each of ``n`` frame times ``t0 + k dt`` [s]."""

    def __init__(self, t0: float, dt: float, n: int) -> None:
        self.times = t0 + dt * np.arange(n)
        self.n = n
        self.k = 0
        self.next_t = float(self.times[0]) if n else math.inf
        self.states: list[np.ndarray] = []

    @property
    def done(self) -> bool:
        return self.k >= self.n

    def capture(self, cell) -> None:
        t = cell.data.time
        while self.k < self.n and t >= self.next_t - 1e-9:
            self.states.append(cell.data.qpos.copy())
            self.k += 1
            self.next_t = float(self.times[self.k]) if self.k < self.n else math.inf


class RecordingBackend:
    """The physics backend, logging where each pool product is, and when."""

    def __init__(self, inner: PhysicsBackend) -> None:
        self.inner, self.cell = inner, inner.cell
        self.name, self.table = inner.name, inner.table
        self.log: list[tuple] = []  # (t, seq, kind, pool index, payload)
        self.speeds: list[tuple[float, float]] = []

    def _add(self, t: float, kind: str, index: int | None, payload=None) -> None:
        if index is not None:
            self.log.append((t, len(self.log), kind, index, payload))

    def reset(self) -> None:
        self.inner.reset()

    def expected_cycle_time(self, sf: float) -> float:
        return self.inner.expected_cycle_time(sf)

    def begin(self, t: float, sf: float, rng):
        out = self.inner.begin(t, sf, rng)
        self.speeds.append((t, sf))
        self._add(t, "robot", self.cell.current)
        return out

    def place(self, t: float, slot: int):
        index = self.cell.current
        place_s, scrapped = self.inner.place(t, slot)
        if not scrapped:
            self._add(t + place_s, "slot", self.cell.slots[slot], self.cell.product_qpos(self.cell.slots[slot]))
        else:
            self._add(t + place_s, "parked", index)
        return place_s, scrapped

    def take(self, t: float, slot: int) -> None:
        index = self.cell.slots.get(slot)
        self.inner.take(t, slot)
        self._add(t, "human", index)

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
        self._speed_t = [t for t, _ in self.backend.speeds]
        robot = sorted((r for r in self.line.trace if r[2] == "robot"), key=lambda r: r[1])
        human = sorted((r for r in self.line.trace if r[2] == "human"), key=lambda r: r[1])
        self._robot_end = [r[1] for r in robot]
        self._robot = robot
        self._robot_idle = np.cumsum([0.0] + [r[8] for r in robot])
        self._human_end = [r[1] for r in human]
        self._human = human
        self._human_idle = np.cumsum([0.0] + [r[8] for r in human])
        self._human_start = sorted(r[0] for r in human)
        self._human_by_start = sorted(human, key=lambda r: r[0])

    def apply(self, k: int, data: mujoco.MjData) -> tuple[int, float | None]:
        """Load frame ``k``'s state into ``data``, products placed as the line has them.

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
        j = bisect.bisect_right(self._human_start, t) - 1
        progress = None
        if j >= 0:
            row = self._human_by_start[j]
            if t < row[1]:
                progress = (t - row[0]) / max(row[1] - row[0], 1e-9)
        return in_buffer, progress

    def hud(self, k: int, buffer: int, calendar: Calendar) -> HudState:
        t = float(self.clock.times[k])
        shift = calendar.at(t)
        i = bisect.bisect_right(self._speed_t, t) - 1
        sf = self.backend.speeds[i][1] if i >= 0 else self.cfg.robot.initial_speed
        r = bisect.bisect_right(self._robot_end, t)
        h = bisect.bisect_right(self._human_end, t)
        return HudState(
            t=t, weekday=shift.weekday_name, shift=shift.shift_name, operator=shift.operator_id,
            speed_factor=sf, robot_ct=self._robot[r - 1][7] if r else None,
            human_ct=self._human[h - 1][7] if h else None, buffer=buffer,
            capacity=self.cfg.line.buffer_capacity, robot_idle=float(self._robot_idle[r]),
            human_idle=float(self._human_idle[h]), title=self.title,
        )


def record(cfg: TwinConfig, policy: str, seconds: float, fps: int, speedup: float, seed: int,
           start_s: float = 0.0) -> Recording:
    """Pass 1: run the line on the physics backend and keep the frame states."""
    n = int(round(seconds * fps))
    if n < 1:
        raise TwinError(f"--seconds {seconds} at --fps {fps} gives no frame; ask for at least one")
    backend = RecordingBackend(PhysicsBackend(cfg))
    controller = make_controller(policy, cfg, backend)
    calendar = Calendar(cfg.line)
    span = start_s + n * speedup / fps
    days = max(1, math.ceil(span / calendar.day_s))
    line = Line(cfg, backend, np.random.default_rng(seed), days=days)
    clock = FrameClock(start_s, speedup / fps, n)
    backend.cell.frame_clock = clock
    t0 = time.perf_counter()
    while not clock.done and not line.done:
        line.step(controller(line.observe()))
    backend.cell.frame_clock = None
    if not clock.done:
        raise TwinError("the run ended before the clip did; ask for fewer --seconds or a smaller --speedup")
    title = f"{getattr(controller, 'name', policy)}".split("/")[-1]
    return Recording(cfg, backend, line, clock, title, time.perf_counter() - t0)


def render_video(recordings: list[Recording], out: Path, width: int, height: int, fps: int,
                 camera: str, progress: bool = True) -> dict:
    """Pass 2: compose the frames of one recording, or several side by side."""
    first = recordings[0]
    cell = first.backend.cell
    model = cell.model
    if camera not in names.CAMERAS:
        raise TwinError(f"unknown camera {camera!r}; use one of {', '.join(names.CAMERAS)}")
    data = mujoco.MjData(model)
    renderer = OffscreenRenderer(model, width, height, VIDEO)
    writer = Mp4Writer(out, width * len(recordings), height, fps)
    calendar = Calendar(first.cfg.line)
    human_site = model.site(names.HUMAN_WORK_SITE).id
    n = first.clock.n
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=n, unit="frame", dynamic_ncols=True, mininterval=1.0)
    t0 = time.perf_counter()
    render_s = 0.0
    # Drawing the HUD and piping to the encoder run on a second thread while the
    # next frame renders (MuJoCo's render and the pipe write release the GIL).
    jobs: queue.Queue = queue.Queue(maxsize=4)
    failure: list[BaseException] = []

    def finish_frames() -> None:
        try:
            while (job := jobs.get()) is not None:
                panes = [draw_progress(draw_hud(img, hud), uv, done) for img, hud, uv, done in job]
                writer.write(panes[0] if len(panes) == 1 else np.hstack(panes))
                if bar is not None:
                    bar.update(1)
        except BaseException as exc:  # surfaced in the main thread below
            failure.append(exc)
            while jobs.get() is not None:
                pass

    worker = threading.Thread(target=finish_frames, daemon=True)
    worker.start()
    try:
        for k in range(n):
            job = []
            for rec in recordings:
                buffer, done = rec.apply(k, data)
                mujoco.mj_kinematics(model, data)
                mujoco.mj_camlight(model, data)
                t1 = time.perf_counter()
                img = renderer.render(data, camera).copy()
                render_s += time.perf_counter() - t1
                uv = project(model, data, camera, data.site_xpos[human_site], width, height)
                job.append((img, rec.hud(k, buffer, calendar), uv, done))
            if failure:
                break
            jobs.put(job)
        jobs.put(None)
        worker.join()
        if failure:
            raise failure[0]
        writer.close()
    except BaseException:
        if worker.is_alive():
            jobs.put(None)
            worker.join()
        writer.abort()
        raise
    finally:
        renderer.close()
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - t0
    return {"frames": writer.frames, "compose_wall_s": wall, "render_s": render_s,
            "physics_wall_s": sum(r.physics_wall_s for r in recordings)}
