"""``twin render --bench``: the video pipeline against the raw renderer, same run.

* ``raw_fps``: ``Renderer.render`` alone over the recorded frames (the limit);
* ``pipeline_fps``: the same frames with state restore, HUD, progress bar and
  H.264 encoding; ``pipeline_cost_pct`` is its excess time over raw;
* ``clip_wall_s``: a 20 s clip at 30 fps made end to end, physics included.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mujoco

from twin.config import load_config
from twin.render.episode import record, render_video
from twin.render.renderer import VIDEO, OffscreenRenderer

__all__ = ["run_render_bench"]


def run_render_bench(width: int = 640, height: int = 480, frames: int = 150, speedup: float = 5.0) -> dict:
    cfg = load_config()
    rec = record(cfg, "static", frames / 30.0, 30, speedup, seed=0)
    model = rec.backend.cell.model
    data = mujoco.MjData(model)
    renderer = OffscreenRenderer(model, width, height, VIDEO)
    for k in range(5):
        rec.apply(k, data)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        renderer.render(data, "overview")
    t0 = time.perf_counter()
    for k in range(frames):
        rec.apply(k, data)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        renderer.render(data, "overview")
    raw = time.perf_counter() - t0
    renderer.close()
    with tempfile.TemporaryDirectory() as tmp:
        stats = render_video([rec], Path(tmp) / "bench.mp4", width, height, 30, "overview", progress=False)
        t0 = time.perf_counter()
        clip = record(cfg, "static", 20.0, 30, speedup, seed=1)
        clip_stats = render_video([clip], Path(tmp) / "clip.mp4", width, height, 30, "overview", progress=False)
        clip_wall = time.perf_counter() - t0
    pipeline = stats["compose_wall_s"]
    return {
        "size": f"{width}x{height}",
        "frames": frames,
        "raw_fps": frames / raw,
        "pipeline_fps": frames / pipeline,
        "pipeline_cost_pct": (pipeline / raw - 1.0) * 100.0,
        "clip_frames": clip_stats["frames"],
        "clip_wall_s": clip_wall,
        "clip_physics_wall_s": clip_stats["physics_wall_s"],
    }
