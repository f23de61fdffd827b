"""``twin render --bench``: the video pipeline against the raw renderer, same run.

* ``raw_fps``: ``Renderer.render`` alone over the recorded frames (the limit);
* ``pipeline_fps``: the same frames with state restore, the glue bead overlay,
  HUD, progress bar and H.264 encoding; ``pipeline_cost_pct`` is its excess time over raw;
* ``clip_wall_s``: a 20 s clip at 30 fps made end to end, physics included.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import mujoco

from twin.config import load_config
from twin.render.composite import render_video
from twin.render.record import record
from twin.render.renderer import VIDEO, OffscreenRenderer

__all__ = ["run_render_bench"]


def _raw_seconds(rec, renderer, model, data, frames: int) -> float:
    t0 = time.perf_counter()
    for k in range(frames):
        rec.apply(k, data)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        renderer.render(data, "overview")
    return time.perf_counter() - t0


def run_render_bench(width: int = 640, height: int = 480, frames: int = 150, speedup: float = 5.0,
                     repeats: int = 5) -> dict:
    """Raw and pipeline rates, interleaved ``repeats`` times on the same frames;
    medians (this machine is shared and noisy)."""
    import statistics

    cfg = load_config()
    rec = record(cfg, "static", frames / 30.0, 30, speedup, seed=0)
    model = rec.backend.cell.model
    data = mujoco.MjData(model)
    raw, pipe = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeats):
            renderer = OffscreenRenderer(model, width, height, VIDEO)
            try:
                _raw_seconds(rec, renderer, model, data, 5)
                raw.append(_raw_seconds(rec, renderer, model, data, frames))
            finally:
                renderer.close()
            stats = render_video([rec], Path(tmp) / "bench.mp4", width, height, 30, "overview", progress=False)
            pipe.append(stats["compose_wall_s"])
        t0 = time.perf_counter()
        clip = record(cfg, "static", 20.0, 30, speedup, seed=1)
        clip_stats = render_video([clip], Path(tmp) / "clip.mp4", width, height, 30, "overview", progress=False)
        clip_wall = time.perf_counter() - t0
    raw_s, pipe_s = statistics.median(raw), statistics.median(pipe)
    ratios = sorted(p / r for p, r in zip(pipe, raw))
    return {
        "size": f"{width}x{height}",
        "frames": frames,
        "repeats": repeats,
        "raw_fps": frames / raw_s,
        "pipeline_fps": frames / pipe_s,
        "pipeline_cost_pct": (pipe_s / raw_s - 1.0) * 100.0,
        "pipeline_cost_pct_range": [(ratios[0] - 1) * 100.0, (ratios[-1] - 1) * 100.0],
        "clip_frames": clip_stats["frames"],
        "clip_wall_s": clip_wall,
        "clip_physics_wall_s": clip_stats["physics_wall_s"],
    }
