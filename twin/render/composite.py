"""Episode videos, pass 2: compose the recorded frames into an H.264 file with the HUD.

Each frame's state is restored from its :class:`twin.render.record.Recording`, the products
in the buffer and at the manual station are put where the line says they are at that
instant, the operator is posed for that instant and the product it works on goes with it,
the glue bead laid so far is added to the scene (:mod:`twin.render.bead`), the scene is
rendered (:class:`twin.render.renderer.OffscreenRenderer`), the HUD and the operator's
progress bar are drawn on a second thread, and the frame goes to the encoder
(:class:`twin.render.video.Mp4Writer`). Two recordings are composed side by side.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from pathlib import Path

import mujoco
import numpy as np

from twin.cell import names
from twin.human.calendar import Calendar
from twin.io import check_output_file
from twin.progress import bar
from twin.render.hud import draw_hud, draw_progress
from twin.render.record import Recording, check_fps
from twin.render.renderer import VIDEO, OffscreenRenderer, check_camera, project
from twin.render.video import Mp4Writer

__all__ = ["render_video"]


def render_video(recordings: list[Recording], out: Path, width: int, height: int, fps: int,
                 camera: str, progress: bool = True) -> dict:
    """Pass 2: compose the frames of one recording, or several side by side, into the MP4 ``out``.

    ``out`` (checked first: a writable ``.mp4`` path, not a folder) appears only
    once complete. On any exit before that (an error, Ctrl-C, :class:`twin.io.Terminated`)
    the HUD thread is stopped, ffmpeg is killed and reaped and the temporary file
    removed. ``progress`` shows a bar through :func:`twin.progress.bar`.
    Returns frames, compose_wall_s [s], render_s [s] and physics_wall_s [s].
    """
    out = check_output_file(out, "--out", (".mp4",))
    camera = check_camera(camera)
    fps = check_fps(fps)
    first = recordings[0]
    model = first.backend.cell.model
    data = mujoco.MjData(model)
    t0 = time.perf_counter()
    renderer = OffscreenRenderer(model, width, height, VIDEO, safety_mode=first.safety_mode)
    try:
        writer = Mp4Writer(out, width * len(recordings), height, fps)
        try:
            with bar(first.clock.n, "render", unit="frame", progress=progress) as pbar:
                render_s = _compose(recordings, renderer, writer, data, camera, pbar)
            writer.close()
        except BaseException:
            writer.abort()
            raise
    finally:
        renderer.close()
    return {"frames": writer.frames, "compose_wall_s": time.perf_counter() - t0, "render_s": render_s,
            "physics_wall_s": sum(r.physics_wall_s for r in recordings)}


def _compose(recordings: list[Recording], renderer: OffscreenRenderer, writer: Mp4Writer, data: mujoco.MjData,
             camera: str, pbar) -> float:
    """Render every frame here and hand it to a HUD thread that draws and encodes it;
    the thread is stopped on every exit. Returns the time spent in ``Renderer.render`` [s]."""
    first = recordings[0]
    model = first.backend.cell.model
    calendar = Calendar(first.cfg.line)
    spec = first.backend.cell.cell
    human_site = model.site(names.cell_names(spec).site(spec.human.work)).id
    width, height = renderer.width, renderer.height
    # Drawing the HUD and piping to the encoder run on a second thread while the
    # next frame renders (MuJoCo's render and the pipe write release the GIL).
    jobs: queue.Queue = queue.Queue(maxsize=4)
    stop = threading.Event()
    failure: list[BaseException] = []

    def finish_frames() -> None:
        try:
            while not stop.is_set() and (job := jobs.get()) is not None:
                panes = [draw_progress(draw_hud(img, hud), uv, done) for img, hud, uv, done in job]
                writer.write(panes[0] if len(panes) == 1 else np.hstack(panes))
                pbar.update(1)
        except BaseException as exc:  # surfaced in the main thread
            failure.append(exc)
            stop.set()

    def hand_over(job) -> None:
        while not stop.is_set():  # never block on a thread that has stopped
            try:
                jobs.put(job, timeout=0.1)
                return
            except queue.Full:
                pass

    worker = threading.Thread(target=finish_frames, name="twin-hud", daemon=True)
    worker.start()
    render_s = 0.0
    try:
        for k in range(first.clock.n):
            if stop.is_set():
                break
            job = []
            for rec in recordings:
                if renderer.safety_mode != rec.safety_mode:  # side by side: each pane its own config
                    renderer.set_safety_mode(rec.safety_mode)
                buffer, done = rec.apply(k, data)
                mujoco.mj_kinematics(model, data)
                mujoco.mj_camlight(model, data)
                t1 = time.perf_counter()
                img = renderer.render(data, camera, rec.bead_overlay(k, data)).copy()
                render_s += time.perf_counter() - t1
                uv = project(model, data, camera, data.site_xpos[human_site], width, height)
                job.append((img, rec.hud(k, buffer, calendar), uv, done))
            hand_over(job)
        hand_over(None)
        # Timed joins: a signal (Ctrl-C, SIGTERM) that the kernel hands to another thread
        # (the HUD thread, Mesa's) does not interrupt a blocking join, and Python runs its
        # handler only when the main thread gets back to bytecode.
        while worker.is_alive():
            worker.join(timeout=0.1)
    finally:
        if worker.is_alive():  # interrupted: stop the thread, even from a write to a stalled encoder
            stop.set()
            writer.kill()
            with contextlib.suppress(queue.Full):
                jobs.put_nowait(None)
            worker.join(timeout=10.0)
    if failure:
        raise failure[0]
    return render_s
