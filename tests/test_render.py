"""Offscreen stills and episode videos."""

import os

import imageio_ffmpeg
import mujoco
import numpy as np
import pytest

from twin.cell import names
from twin.cell.spec import load_cell
from twin.config import load_config
from twin.render.composite import render_video
from twin.render.record import record
from twin.render.hud import HudState, draw_hud
from twin.render.renderer import STILL, OffscreenRenderer, project
from twin.robot.physics import PhysicsCell

from helpers import spawn_twin

NAMES = names.cell_names(load_cell())


def _robot_body_ids(model):
    ids = set()
    for b in range(model.nbody):
        if model.body(b).name.startswith((NAMES.arm_prefix, NAMES.tool_prefix)):
            ids.add(b)
    return ids


@pytest.mark.parametrize("camera", ["overview", "closeup"])
def test_still_shows_the_arm_where_the_model_says_it_is(camera):
    cell = PhysicsCell()
    cell.run_cycle(1.0, np.random.default_rng(0), 0)
    cell.begin_cycle(1.0, np.random.default_rng(1))
    model, data = cell.model, cell.data
    renderer = OffscreenRenderer(model, 640, 480, STILL)
    img = renderer.render(data, camera)
    renderer.close()
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    seg = mujoco.Renderer(model, 480, 640)
    seg.enable_segmentation_rendering()
    seg.update_scene(data, camera)
    ids = seg.render()
    seg.close()
    robot = _robot_body_ids(model)
    hits = 0
    for site in (NAMES.flange_site, NAMES.tcp_site):
        u, v = project(model, data, camera, data.site(site).xpos, 640, 480)
        assert 0 <= u < 640 and 0 <= v < 480
        window = ids[int(v) - 4 : int(v) + 5, int(u) - 4 : int(u) + 5].reshape(-1, 2)
        geoms = [g for g, t in window if t == mujoco.mjtObj.mjOBJ_GEOM and g >= 0]
        hits += any(model.geom_bodyid[g] in robot for g in geoms)
        # ...and not the background there.
        patch = img[int(v) - 4 : int(v) + 5, int(u) - 4 : int(u) + 5]
        assert patch.std() > 0 or patch.mean() > 0
    assert hits == 2


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    cfg = load_config()
    rec = record(cfg, "static", seconds=2.0, fps=15, speedup=2.0, seed=0)
    out = tmp_path_factory.mktemp("video") / "episode.mp4"
    stats = render_video([rec], out, 320, 240, 15, "overview", progress=False)
    return rec, out, stats


def test_video_has_seconds_times_fps_frames_of_the_asked_size(clip):
    rec, out, stats = clip
    assert stats["frames"] == 30
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = reader.__next__()
    frames = [np.frombuffer(f, dtype=np.uint8) for f in reader]
    assert meta["size"] == (320, 240) and meta["codec"].startswith("h264")
    assert len(frames) == 30
    assert not any(p.name.startswith(".") for p in out.parent.iterdir())  # no temporary left


def test_consecutive_frames_differ_while_the_arm_moves(clip):
    rec = clip[0]
    model = rec.backend.cell.model
    data = mujoco.MjData(model)
    renderer = OffscreenRenderer(model, 320, 240, STILL)
    frames = []
    for k in range(0, 10):
        rec.apply(k, data)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        frames.append(renderer.render(data, "overview").astype(int))
    renderer.close()
    # Frames are 1/15 x 2 s of sim apart at the start of a cycle, while the arm travels.
    assert all(np.abs(a - b).sum() > 0 for a, b in zip(frames, frames[1:]))
    times = rec.clock.times
    assert np.allclose(np.diff(times), 2.0 / 15)


def test_hud_text_changes_with_the_state():
    base = dict(t=100.0, weekday="mon", shift="am", operator=1, speed_factor=1.0, robot_ct=50.0,
                human_ct=44.0, buffer=3, capacity=10, robot_idle=0.0, human_idle=12.0)
    a = draw_hud(np.zeros((240, 320, 3), np.uint8), HudState(**base))
    b = draw_hud(np.zeros((240, 320, 3), np.uint8), HudState(**{**base, "speed_factor": 1.25}))
    c = draw_hud(np.zeros((240, 320, 3), np.uint8), HudState(**{**base, "buffer": 7}))
    assert np.abs(a.astype(int) - b).sum() > 0 and np.abs(a.astype(int) - c).sum() > 0


def test_a_missing_gl_stack_gives_a_clear_error(tmp_path):
    env = dict(os.environ, MUJOCO_GL="egl", __EGL_VENDOR_LIBRARY_FILENAMES=str(tmp_path / "none.json"))
    proc = spawn_twin("render", "--still", "--out", str(tmp_path / "x.png"), env=env)
    assert proc.returncode == 2
    assert "twin: error:" in proc.stderr and "OpenGL" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.png").exists()
