"""H.264 MP4 writing through imageio-ffmpeg (its ffmpeg binary ships libx264).

opencv-python-headless cannot encode H.264, so OpenCV only draws the HUD and
ffmpeg encodes, in its own process (on the second core). Frames go to a
temporary file beside the target, renamed over it only once the encoder has
finished: an interrupted render never leaves a corrupt file under the final name.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from twin.errors import TwinError

__all__ = ["Mp4Writer"]


class Mp4Writer:
    """Write (H, W, 3) uint8 RGB frames to an H.264 MP4 (yuv420p, plays in browsers)."""

    def __init__(self, path: Path, width: int, height: int, fps: int) -> None:
        import imageio_ffmpeg

        if width % 2 or height % 2:
            raise TwinError(f"video size {width}x{height} must be even in both dimensions for H.264")
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._tmp = self.path.with_name(f".{self.path.stem}.tmp-{os.getpid()}{self.path.suffix}")
        self._gen = imageio_ffmpeg.write_frames(
            str(self._tmp), (width, height), fps=fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", quality=None, bitrate=None, macro_block_size=2,
            output_params=["-preset", "ultrafast", "-crf", "31", "-threads", "1", "-movflags", "+faststart"],
            ffmpeg_log_level="error",
        )
        self._gen.send(None)
        self.frames = 0

    def write(self, frame: np.ndarray) -> None:
        self._gen.send(np.ascontiguousarray(frame))
        self.frames += 1

    def close(self) -> None:
        """Finish encoding and move the file into place."""
        self._gen.close()
        os.replace(self._tmp, self.path)

    def abort(self) -> None:
        try:
            self._gen.close()
        finally:
            if self._tmp.exists():
                self._tmp.unlink()
