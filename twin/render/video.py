"""H.264 MP4 writing through the ffmpeg binary that imageio-ffmpeg ships (with libx264).

opencv-python-headless cannot encode H.264, so OpenCV only draws the HUD and
ffmpeg encodes, in its own process (on the second core). The writer owns that
process (``imageio_ffmpeg.write_frames`` hides it in a generator whose ``close()``
waits without limit for the encoder, and only kills it, unreaped, on Ctrl-C), so
that every exit path can stop it:

* the target is checked before ffmpeg starts (:func:`twin.io.check_output_file`);
* frames go to a unique temporary name beside the target
  (:func:`twin.io.temp_path`), renamed over it only once ffmpeg has finished
  with status 0, so an interrupted render never leaves a file under the final name;
* :meth:`Mp4Writer.abort` (run on any exception, ``KeyboardInterrupt`` and
  :class:`twin.io.Terminated` included) kills ffmpeg, reaps it (no zombie) and
  removes the temporary file, even when the encoder has stalled.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import tempfile
from pathlib import Path
from typing import Self

import numpy as np

from twin.errors import TwinError
from twin.io import check_output_file, temp_path

__all__ = ["Mp4Writer"]

_REAP_S = 5.0
"""How long :meth:`Mp4Writer.abort` waits for a killed ffmpeg to be reaped [s]."""


class Mp4Writer:
    """Write (height, width, 3) uint8 RGB frames to an H.264 MP4 (yuv420p, plays in browsers).

    ``width`` x ``height`` [px] (even), ``fps`` [frames per video s]; ``path`` must
    end in .mp4 and lie in an existing writable folder.

    Use :meth:`close` to finish, or :meth:`abort` to discard; as a context manager
    it closes on success and aborts on any exception. :meth:`write` may run on
    another thread than :meth:`close` / :meth:`abort`, and :meth:`kill` may be
    called from any thread to unblock a write to a stalled encoder.

    Raises:
        TwinError: an odd size, an unusable ``path`` (naming ``flag``), or a
            failed encoder.
    """

    def __init__(self, path: str | Path, width: int, height: int, fps: int, flag: str = "--out") -> None:
        import imageio_ffmpeg

        if width % 2 or height % 2:
            raise TwinError(f"video size {width}x{height} must be even in both dimensions for H.264")
        self.path = check_output_file(path, flag, (".mp4",))
        self.width, self.height = int(width), int(height)
        self.frames = 0
        self._tmp = temp_path(self.path)
        try:
            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except RuntimeError as exc:
            raise TwinError(f"no ffmpeg binary for H.264 ({exc}); reinstall imageio-ffmpeg") from None
        cmd = [
            exe, "-y", "-loglevel", "error",
            "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", f"{self.width}x{self.height}", "-r", str(int(fps)),
            "-i", "-", "-an", "-c:v", "libx264", "-pix_fmt", "yuv420p", "-preset", "ultrafast", "-crf", "31",
            "-threads", "1", "-movflags", "+faststart", "-f", "mp4", str(self._tmp),
        ]
        self._log = tempfile.TemporaryFile()  # noqa: SIM115 (ffmpeg's stderr, closed in close/abort)
        try:
            # Its own session: a Ctrl-C at the terminal reaches Python, which then stops ffmpeg.
            self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                          stderr=self._log, start_new_session=True)
        except OSError as exc:
            self._log.close()
            raise TwinError(f"the H.264 encoder {cmd[0]} could not start ({exc.strerror}); "
                            "reinstall imageio-ffmpeg") from None

    def write(self, frame: np.ndarray) -> None:
        """Append one (height, width, 3) uint8 RGB frame."""
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(f"expected a ({self.height}, {self.width}, 3) uint8 frame, got {frame.shape} "
                             f"{frame.dtype}")
        try:
            self._proc.stdin.write(np.ascontiguousarray(frame).data)
        except (OSError, ValueError):  # a dead encoder (EPIPE) or a writer already aborted
            raise TwinError(f"the H.264 encoder stopped after {self.frames} frames{self._ffmpeg_says()}") from None
        self.frames += 1

    def close(self) -> None:
        """Finish encoding and move the file into place; on any failure or interruption,
        :meth:`abort` (the target is then left as it was)."""
        try:
            try:
                self._proc.stdin.close()
            except OSError:
                pass  # ffmpeg already gone; its status says why
            rc = self._wait()
            if rc != 0:
                raise TwinError(f"the H.264 encoder failed (status {rc}) after {self.frames} frames"
                                f"{self._ffmpeg_says()}")
            os.replace(self._tmp, self.path)
        except BaseException:
            self.abort()
            raise
        self._log.close()

    def _wait(self) -> int:
        """ffmpeg's exit status, waiting in 0.1 s slices: a signal delivered to another
        thread does not interrupt a blocking wait, and the main thread must get back to
        Python to run the handler (Ctrl-C, SIGTERM) while a stalled encoder never exits."""
        while True:
            try:
                return self._proc.wait(timeout=0.1)
            except subprocess.TimeoutExpired:
                continue

    def kill(self) -> None:
        """Stop ffmpeg now (SIGKILL), without waiting; safe from any thread, and twice."""
        if self._proc.poll() is None:
            with contextlib.suppress(OSError):
                self._proc.kill()

    def abort(self) -> None:
        """Discard the video: kill ffmpeg, reap it, remove the temporary file. Never raises
        an ``Exception``; safe to call twice and after :meth:`close`."""
        try:
            self.kill()
            with contextlib.suppress(subprocess.TimeoutExpired):
                self._proc.wait(timeout=_REAP_S)  # SIGKILL is immediate unless the process is in the kernel
        finally:  # even if a second signal interrupts the wait
            with contextlib.suppress(OSError, ValueError):
                self._proc.stdin.close()
            with contextlib.suppress(OSError):
                self._tmp.unlink()
            with contextlib.suppress(OSError):
                self._log.close()

    def _ffmpeg_says(self) -> str:
        try:
            self._log.seek(0)
            text = " ".join(self._log.read()[-300:].decode("utf-8", "replace").split())
        except (OSError, ValueError):
            return ""
        return f"; ffmpeg says: {text}" if text else ""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()
