"""Offscreen rendering of the cell through MuJoCo's ``Renderer`` (EGL by default).

``MUJOCO_GL=egl`` is set by ``import twin`` unless the user chose a backend.
On this machine EGL runs on Mesa's software rasteriser, where the render
settings decide the frame rate. Measured at 640x480 on the overview camera
(``twin render --bench``):

=====================================  ======
setting                                 frames/s
=====================================  ======
shadows + reflections + 4x MSAA        ~9
no shadows, no reflections, 4x MSAA    ~23
no shadows, no reflections, no MSAA    ~42
=====================================  ======

So stills use :data:`STILL` (shadows, 4x MSAA, one shadow-casting light) and
videos :data:`VIDEO` (no shadows, reflections or MSAA).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from twin.errors import TwinError

__all__ = ["RenderSettings", "STILL", "VIDEO", "OffscreenRenderer", "project"]

_GL_HINT = (
    "offscreen rendering needs an OpenGL stack: EGL (Debian: apt-get install libegl1 libgl1-mesa-dri, "
    "then MUJOCO_GL=egl) or OSMesa (apt-get install libosmesa6, then MUJOCO_GL=osmesa)"
)


@dataclass(frozen=True)
class RenderSettings:
    shadows: bool
    reflections: bool
    multisamples: int
    """Offscreen MSAA samples (model.vis.quality.offsamples)."""


STILL = RenderSettings(shadows=True, reflections=False, multisamples=4)
VIDEO = RenderSettings(shadows=False, reflections=False, multisamples=0)


class OffscreenRenderer:
    """Render (H, W, 3) uint8 RGB frames of ``model`` from its named cameras.

    Raises:
        TwinError: the GL stack is missing, or the size exceeds the framebuffer.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, settings: RenderSettings) -> None:
        if width < 16 or height < 16:
            raise TwinError(f"image size {width}x{height} is too small; use at least 16x16")
        model.vis.quality.offsamples = settings.multisamples
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        try:
            self._renderer = mujoco.Renderer(model, height, width)
        except Exception as exc:  # mujoco raises RuntimeError/FatalError/ImportError variants
            detail = " ".join(str(exc).split())[:120]
            raise TwinError(f"{_GL_HINT} ({type(exc).__name__}: {detail})") from None
        self.settings = settings
        self.width, self.height = width, height
        self.model = model

    def render(self, data: mujoco.MjData, camera: str) -> np.ndarray:
        r = self._renderer
        r.update_scene(data, camera)
        r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.settings.shadows
        r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.settings.reflections
        return r.render()

    def close(self) -> None:
        self._renderer.close()


def project(model: mujoco.MjModel, data: mujoco.MjData, camera: str, point: np.ndarray,
            width: int, height: int) -> tuple[float, float]:
    """Pixel (u, v) of world ``point`` (3,) [m] in ``camera``'s image of ``width`` x ``height``."""
    cam = model.camera(camera).id
    pos = data.cam_xpos[cam]
    rot = data.cam_xmat[cam].reshape(3, 3)  # columns: camera x (right), y (up), -z (forward)
    p = rot.T @ (np.asarray(point, dtype=float) - pos)
    fovy = np.radians(model.cam_fovy[cam])
    f = 0.5 * height / np.tan(0.5 * fovy)
    u = width / 2 + f * p[0] / -p[2]
    v = height / 2 - f * p[1] / -p[2]
    return float(u), float(v)
