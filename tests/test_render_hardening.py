"""Renders fail cleanly: no temporary file, no ffmpeg process, no thread left behind; bad
numbers, paths and cameras are refused before any work, with one line naming the flag."""

import contextlib
import io
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import cv2
import imageio_ffmpeg
import numpy as np
import pytest

from twin import progress
from twin.config import load_config
from twin.errors import TwinError
from twin.io import Terminated
from twin.render.composite import render_video
from twin.render.record import record
from twin.render.renderer import check_camera, save_png
from twin.render.video import Mp4Writer

# The driver runs the real CLI with SIGTERM turned into Terminated, and on the way out
# reports the child processes (running or zombie) and Python threads still around.
DRIVER = textwrap.dedent("""
    import faulthandler, json, os, signal, sys, threading
    from twin import cli, io as tio
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # the test asks for stacks if it hangs
    tio.install_sigterm_handler()
    rc = None
    try:
        rc = cli.main(sys.argv[1:])
    except tio.Terminated:
        rc = 143
    finally:
        kids = []
        for d in filter(str.isdigit, os.listdir("/proc")):
            try:
                stat = open(f"/proc/{d}/stat").read()
            except OSError:
                continue
            fields = stat.rsplit(")", 1)[1].split()
            if int(fields[1]) == os.getpid():
                kids.append([int(d), fields[0], stat[stat.index("(") + 1 : stat.rindex(")")]])
        threads = [t.name for t in threading.enumerate() if t is not threading.main_thread()]
        print("REPORT " + json.dumps({"rc": rc, "children": kids, "threads": threads}), flush=True)
    sys.exit(rc if rc is not None else 1)
""")


def _children(pid: int) -> dict[int, str]:
    """{pid: state letter} of the encoders (ffmpeg processes) whose parent is ``pid``; other
    children (the session's Ray) do not count."""
    out = {}
    for d in filter(str.isdigit, os.listdir("/proc")):
        try:
            text = Path(f"/proc/{d}/stat").read_text()
        except OSError:
            continue
        comm, rest = text.split("(", 1)[1].rsplit(")", 1)
        fields = rest.split()
        if int(fields[1]) == pid and comm.startswith("ffmpeg"):
            out[int(d)] = fields[0]
    return out


def _state(pid: int) -> str | None:
    """The state letter of ``pid`` (R, S, T, Z...), or None if there is no such process."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return None


def _temps(folder: Path) -> list[Path]:
    return sorted(folder.glob(".*.tmp-*"))


def _wait_for(predicate, timeout_s: float, step_s: float = 0.02):
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(step_s)
    return predicate()


@contextlib.contextmanager
def _deadline(seconds: float):
    """Fail (instead of hanging) if the block runs longer than ``seconds``."""

    def expire(signum, frame):
        raise TimeoutError(f"still running after {seconds} s")

    old = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


@pytest.fixture(scope="module")
def cfg():
    return load_config()


@pytest.fixture(scope="module")
def short_rec(cfg):
    """Half a second of video at 10 fps."""
    return record(cfg, "static", seconds=0.5, fps=10, speedup=1.0, seed=0)


@pytest.fixture(scope="module")
def long_rec(cfg):
    """40 s of video at 30 fps (1200 frames; renders for a few seconds at 64x48)."""
    return record(cfg, "static", seconds=40.0, fps=30, speedup=1.0, seed=0)


# --- 1. interrupting a video render ---------------------------------------------------------------


@pytest.mark.parametrize("sig, stall", [(signal.SIGTERM, False),
                                        pytest.param(signal.SIGTERM, True, marks=pytest.mark.slow),
                                        (signal.SIGINT, True)],
                         ids=["sigterm", "sigterm-stalled-encoder", "sigint-stalled-encoder"])
def test_a_signal_during_render_leaves_no_file_no_ffmpeg_and_no_thread(tmp_path, sig, stall):
    """``stall``: the encoder is stopped (SIGSTOP) first, as a hung ffmpeg or a full
    pipe would be, so the render is blocked writing to it when the signal comes."""
    driver = tmp_path / "driver.py"
    driver.write_text(DRIVER)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    out = out_dir / "episode.mp4"
    cmd = [sys.executable, str(driver), "render", "--seconds", "60", "--size", "64x48", "--out", str(out)]
    # A shell's background job inherits SIGINT ignored (bash does that without job control),
    # and Python then installs no KeyboardInterrupt handler: give the child SIGINT's default.
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, MUJOCO_GL="egl"),
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    ffmpeg: dict[int, str] = {}
    try:
        assert _wait_for(lambda: _temps(out_dir) or proc.poll() is not None, 120.0), "the render never started"
        assert proc.poll() is None, proc.communicate()
        ffmpeg = _wait_for(lambda: _children(proc.pid), 5.0)
        assert ffmpeg, "no encoder process while the temporary file exists"
        if stall:
            for pid in ffmpeg:
                os.kill(pid, signal.SIGSTOP)
            time.sleep(1.0)  # the pipe and the HUD queue fill up; the render blocks
        t0 = time.monotonic()
        proc.send_signal(sig)
        try:
            stdout, stderr = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGUSR1)  # every thread's stack on stderr, then fail with it
            time.sleep(1.0)
            proc.kill()
            _, stderr = proc.communicate()
            pytest.fail(f"the CLI did not stop within 20 s of the signal; its threads:\n{stderr[-6000:]}")
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        for pid in ffmpeg:  # never leave a stopped encoder behind, whatever happened
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)
    assert took < 8.0, f"took {took:.1f} s to stop"
    report = json.loads(stdout.split("REPORT ", 1)[1])
    assert report["rc"] == (143 if sig == signal.SIGTERM else 130), stderr
    assert report["children"] == [], "ffmpeg still running or a zombie when the CLI returned"
    assert report["threads"] == [], "threads still running when the CLI returned"
    assert "Traceback" not in stderr, stderr
    assert _temps(out_dir) == [] and not out.exists()
    assert all(_state(pid) in (None, "Z") for pid in ffmpeg), "the encoder outlived the CLI"


def test_an_encoder_that_dies_mid_clip_gives_a_twin_error_and_leaves_nothing(tmp_path, long_rec):
    out = tmp_path / "episode.mp4"
    killed: list[int] = []

    def kill_encoder() -> None:
        kids = _wait_for(lambda: _temps(tmp_path) and _children(os.getpid()), 30.0)
        time.sleep(0.3)
        for pid in kids or ():
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    killer = threading.Thread(target=kill_encoder)
    killer.start()
    try:
        with _deadline(60), pytest.raises(TwinError, match="encoder"):
            render_video([long_rec], out, 64, 48, 30, "overview", progress=False)
    finally:
        killer.join()
    assert killed
    assert all(_state(pid) is None for pid in killed), "the killed encoder was not reaped"
    assert list(tmp_path.iterdir()) == []
    assert [t.name for t in threading.enumerate() if t.name == "twin-hud"] == []


def test_two_writers_to_one_target_do_not_share_a_temporary_file(tmp_path):
    out = tmp_path / "clip.mp4"
    a, b = Mp4Writer(out, 32, 32, 10), Mp4Writer(out, 32, 32, 10)
    for k in range(6):
        a.write(np.full((32, 32, 3), 40 * k, np.uint8))
    for k in range(9):
        b.write(np.full((32, 32, 3), 25 * k, np.uint8))
    a.close()
    b.close()
    reader = imageio_ffmpeg.read_frames(str(out))
    reader.__next__()
    assert sum(1 for _ in reader) == 9  # the last writer to finish wins, whole
    assert [p.name for p in tmp_path.iterdir()] == ["clip.mp4"]


def test_an_aborted_writer_leaves_no_file_and_no_process(tmp_path):
    out = tmp_path / "clip.mp4"
    with pytest.raises(KeyboardInterrupt), Mp4Writer(out, 32, 32, 10) as writer:
        writer.write(np.zeros((32, 32, 3), np.uint8))
        kids = _children(os.getpid())
        raise KeyboardInterrupt
    assert kids and all(_state(pid) is None for pid in kids)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["folder", "missing/episode.mp4", "episode.avi"])
def test_an_unusable_out_is_refused_before_anything_is_written(tmp_path, short_rec, name):
    (tmp_path / "folder").mkdir()
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(TwinError, match="--out") as err:
        render_video([short_rec], tmp_path / name, 64, 48, 10, "overview", progress=False)
    assert "\n" not in str(err.value)
    assert sorted(tmp_path.rglob("*")) == before and _temps(tmp_path) == []
    assert not _children(os.getpid())


# --- 2. stills ------------------------------------------------------------------------------------


def test_save_png_writes_the_rgb_image_and_nothing_else(tmp_path):
    img = np.zeros((20, 30, 3), np.uint8)
    img[:, :, 0] = 200  # red
    out = save_png(tmp_path / "still.png", img)
    assert out == tmp_path / "still.png"
    back = cv2.imread(str(out))[:, :, ::-1]
    assert np.array_equal(back, img)
    assert [p.name for p in tmp_path.iterdir()] == ["still.png"]


def test_save_png_interrupted_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    out = tmp_path / "still.png"
    out.write_bytes(b"old")

    def interrupted(path, img):
        Path(path).write_bytes(b"\x89PNG half")
        raise Terminated()

    monkeypatch.setattr(cv2, "imwrite", interrupted)
    with pytest.raises(Terminated):
        save_png(out, np.zeros((8, 8, 3), np.uint8))
    assert out.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["still.png"]


@pytest.mark.parametrize("name", ["folder", "missing/still.png", "still.jpg"])
def test_save_png_refuses_an_unusable_path(tmp_path, name):
    (tmp_path / "folder").mkdir()
    before = sorted(tmp_path.rglob("*"))
    with pytest.raises(TwinError, match="--out"):
        save_png(tmp_path / name, np.zeros((8, 8, 3), np.uint8))
    assert sorted(tmp_path.rglob("*")) == before


# --- 3. numbers, cameras and the GL hint ----------------------------------------------------------


@pytest.mark.parametrize("kwargs, flag", [
    ({"seconds": math.nan}, "--seconds"), ({"seconds": math.inf}, "--seconds"), ({"seconds": 0.0}, "--seconds"),
    ({"seconds": -5.0}, "--seconds"), ({"seconds": 3601.0}, "--seconds"),
    ({"speedup": math.nan}, "--speedup"), ({"speedup": math.inf}, "--speedup"), ({"speedup": 0.0}, "--speedup"),
    ({"speedup": -2.0}, "--speedup"), ({"speedup": 1e9}, "--speedup"),
    ({"start_s": math.nan}, "--start"), ({"start_s": -100.0}, "--start"), ({"start_s": math.inf}, "--start"),
    ({"start_s": 1e9}, "--start"),
    ({"fps": 0}, "--fps"), ({"fps": 100_000}, "--fps"), ({"fps": 2.5}, "--fps"), ({"fps": -30}, "--fps"),
    ({"seconds": 3600.0, "fps": 120}, "--fps"),
    ({"seconds": 3600.0, "speedup": 3600.0}, "working day"),
    ({"start_s": 400_000.0, "seconds": 100.0, "speedup": 1000.0}, "working day"),
])
def test_record_refuses_bad_numbers_at_once_with_one_line_naming_the_flag(cfg, kwargs, flag):
    args = {"seconds": 1.0, "fps": 10, "speedup": 1.0, "start_s": 0.0, **kwargs}
    with _deadline(10), pytest.raises(TwinError) as err:
        record(cfg, "static", args["seconds"], args["fps"], args["speedup"], 0, args["start_s"])
    message = str(err.value)
    assert flag in message and "\n" not in message


def test_an_unknown_camera_is_refused_by_name_before_anything_is_written(tmp_path, short_rec):
    with pytest.raises(TwinError, match="--camera 'top'.*overview, closeup"):
        render_video([short_rec], tmp_path / "e.mp4", 64, 48, 10, "top", progress=False)
    assert list(tmp_path.iterdir()) == []
    assert check_camera("closeup") == "closeup"


def test_the_gl_hint_works_when_mujoco_cannot_load():
    code = textwrap.dedent("""
        import sys
        sys.modules["mujoco"] = None  # as when MUJOCO_GL names a backend that cannot load
        from twin.errors import TwinError
        from twin.render.renderer import STILL, OffscreenRenderer, gl_install_hint
        assert "MUJOCO_GL=egl" in gl_install_hint()
        try:
            OffscreenRenderer(None, 64, 48, STILL)
        except TwinError as exc:
            print(exc)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "OpenGL" in proc.stdout and "apt-get install" in proc.stdout


# --- 4. progress ----------------------------------------------------------------------------------


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("enabled, tty, drawn", [(True, False, False), (False, True, False), (True, True, True)],
                         ids=["pipe", "quiet", "terminal"])
def test_the_render_bar_shows_only_on_a_terminal_without_quiet(tmp_path, short_rec, monkeypatch, enabled, tty,
                                                               drawn):
    stderr = _Terminal() if tty else io.StringIO()
    monkeypatch.setattr(sys, "stderr", stderr)
    progress.set_enabled(enabled)
    try:
        render_video([short_rec], tmp_path / "e.mp4", 64, 48, 10, "overview", progress=True)
    finally:
        progress.set_enabled(True)
    assert ("frame" in stderr.getvalue()) == drawn
