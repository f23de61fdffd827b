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
videos :data:`VIDEO` (no shadows, reflections or MSAA). A still's directional
shadow map covers :data:`STILL`'s ``shadow_clip`` x the model's extent around its
centre: at MuJoCo's default (1 x 3.0 m) the far floor lay outside it and showed
moiré-like speckle (shadow-map lookups off its edge, not the checker texture:
the same floor without shadows is clean); 2.5 x at a 4096 map covers the whole
floor at 3.7 mm a texel.

Each renderer draws from its own copy of the model (:attr:`OffscreenRenderer.model`),
so what it changes for the picture never reaches the physics:

* the shared zone (geom ``shared_zone``) is coloured by the safety mode
  (:func:`zone_rgba`: ``ssm`` amber, ``reduced_zone`` blue, ``off`` grey, none
  given: the model's own translucent green);
* pool products in their parking spot (the model's ``qpos0``, on the floor behind
  the cell) are drawn with alpha 0, i.e. not at all (:meth:`OffscreenRenderer.parked`);
* an operator never posed (its mocap bodies at the model's build pose, arms
  straight up) is drawn at rest (:class:`twin.human.motion.OperatorMotion` with no
  cycle), in a scratch state, so a still shows the operator as videos do when starved.

:func:`save_png` writes
a still atomically; :func:`check_camera` and :func:`gl_install_hint` are the one
camera check and the one GL install hint of the twin (the CLI uses them too).
Importing this module does not import ``mujoco`` (only making a renderer or
checking a camera does), so :func:`gl_install_hint` works when the GL stack
itself is what fails to load.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from twin.errors import TwinError
from twin.io import atomic_path, check_output_file

if TYPE_CHECKING:
    import mujoco

__all__ = ["RenderSettings", "STILL", "VIDEO", "OffscreenRenderer", "project", "check_camera",
           "gl_install_hint", "gl_error_message", "save_png", "zone_rgba", "ZONE_GEOM", "ZONE_RGBA",
           "ZONE_DEFAULT_RGBA", "PARK_TOL_M"]

ZONE_GEOM = "shared_zone"
"""The translucent box over the buffer where robot and operator share the space."""
ZONE_RGBA = {
    "off": (0.78, 0.79, 0.8, 0.2),
    "ssm": (1.0, 0.65, 0.1, 0.22),
    "reduced_zone": (0.25, 0.5, 1.0, 0.25),
}
"""The shared zone's colour per safety mode (``safety.mode``): grey, amber, blue."""
ZONE_DEFAULT_RGBA = (0.2, 0.8, 0.3, 0.12)
"""The shared zone's colour when no mode is given: the MJCF's own translucent green
(a renderer keeps whatever its model has)."""
PARK_TOL_M = 0.01
"""A pool product whose housing is this close to its parking spot [m] is parked (not drawn)."""


def zone_rgba(mode: str | None) -> tuple[float, float, float, float]:
    """The shared zone's RGBA for the safety ``mode`` (a key of :data:`ZONE_RGBA`), or
    :data:`ZONE_DEFAULT_RGBA` for None.

    Raises:
        TwinError: an unknown mode, naming the modes there are.
    """
    if mode is None:
        return ZONE_DEFAULT_RGBA
    if mode not in ZONE_RGBA:
        raise TwinError(f"safety mode {mode!r} has no zone colour; use one of {', '.join(ZONE_RGBA)}")
    return ZONE_RGBA[mode]


def gl_install_hint() -> str:
    """How to install an OpenGL stack for MuJoCo's offscreen rendering (one clause, no prefix)."""
    return ("install EGL (Debian: apt-get install libegl1 libgl1-mesa-dri) and set MUJOCO_GL=egl, "
            "or OSMesa (apt-get install libosmesa6) and set MUJOCO_GL=osmesa")


def gl_error_message(exc: BaseException) -> str:
    """The one-line explanation when MuJoCo cannot load or open its OpenGL backend.

    Names ``MUJOCO_GL``, the error MuJoCo gave (first 120 characters) and
    :func:`gl_install_hint`; without the ``twin: error:`` prefix.
    """
    detail = " ".join(str(exc).split())[:120]
    return (f"offscreen rendering needs an OpenGL stack that MuJoCo can load (MUJOCO_GL="
            f"{os.environ.get('MUJOCO_GL', '')!r}; {type(exc).__name__}: {detail}); {gl_install_hint()}")


def check_camera(name: str, flag: str = "--camera") -> str:
    """``name`` if it is one of the cell's cameras (:data:`twin.cell.names.CAMERAS`).

    Raises:
        TwinError: naming ``flag`` and the cameras there are.
    """
    from twin.cell import names  # twin.cell loads mujoco

    if name not in names.CAMERAS:
        raise TwinError(f"{flag} {name!r} is not a camera of the cell; use one of {', '.join(names.CAMERAS)}")
    return name


def save_png(path: str | Path, img: np.ndarray, flag: str = "--out") -> Path:
    """Write the (H, W, 3) uint8 RGB image ``img`` to the PNG file ``path``, atomically.

    The path is checked before anything is written (an existing folder, a missing
    or read-only parent folder and another suffix are refused, naming ``flag``);
    the image goes to a unique temporary name with the same suffix and is renamed
    over ``path`` only once complete, so an interrupted write leaves nothing.
    Returns ``path`` as a Path.

    Raises:
        TwinError: the path is unusable or the encoder failed.
    """
    import cv2

    path = check_output_file(path, flag, (".png",))
    img = np.asarray(img)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {img.shape} {img.dtype}")
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), np.ascontiguousarray(img[:, :, ::-1])):
            raise TwinError(f"{flag} {path}: the image could not be written (disk full?)")
    return path


@dataclass(frozen=True)
class RenderSettings:
    shadows: bool
    reflections: bool
    multisamples: int
    """Offscreen MSAA samples (model.vis.quality.offsamples)."""
    shadow_clip: float | None = None
    """The directional shadow map's half size in model extents (model.vis.map.shadowclip);
    None keeps the model's."""
    shadow_size: int | None = None
    """The shadow map's size [texels] (model.vis.quality.shadowsize); None keeps the model's."""


STILL = RenderSettings(shadows=True, reflections=False, multisamples=4, shadow_clip=2.5, shadow_size=4096)
VIDEO = RenderSettings(shadows=False, reflections=False, multisamples=0)


class OffscreenRenderer:
    """Render (H, W, 3) uint8 RGB frames of ``model`` from its named cameras.

    The renderer draws from its own copy of ``model`` (:attr:`model`; the caller's
    is not changed), with the shared zone coloured for ``safety_mode``
    (:func:`zone_rgba`; :meth:`set_safety_mode`), parked pool products hidden and an
    operator never posed drawn at rest (see the module's text).

    Raises:
        TwinError: the GL stack is missing, the size exceeds the framebuffer, or the
            safety mode is unknown.
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, settings: RenderSettings,
                 safety_mode: str | None = None) -> None:
        if width < 16 or height < 16:
            raise TwinError(f"image size {width}x{height} is too small; use at least 16x16")
        try:
            import mujoco
        except Exception as exc:  # the GL bindings raise ImportError, AttributeError, RuntimeError
            raise TwinError(gl_error_message(exc)) from None
        zone_rgba(safety_mode)  # an unknown mode fails before the GL context is made
        model = copy.copy(model)  # the renderer's own: colours and alphas change per frame
        model.vis.quality.offsamples = settings.multisamples
        if settings.shadow_clip is not None:
            model.vis.map.shadowclip = settings.shadow_clip
        if settings.shadow_size is not None:
            model.vis.quality.shadowsize = settings.shadow_size
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, height)
        try:
            self._renderer = mujoco.Renderer(model, height, width)
        except Exception as exc:  # mujoco raises RuntimeError/FatalError/ImportError variants
            raise TwinError(gl_error_message(exc)) from None
        self._shadow = mujoco.mjtRndFlag.mjRND_SHADOW
        self._reflection = mujoco.mjtRndFlag.mjRND_REFLECTION
        self.settings = settings
        self.width, self.height = width, height
        self.model = model
        """The renderer's own copy of the model."""
        self._zone = _geom_id(model, ZONE_GEOM)
        self._zone_own = model.geom_rgba[self._zone].copy() if self._zone is not None else None
        self.safety_mode: str | None = None
        self.set_safety_mode(safety_mode)
        self._find_pool(model)
        self._find_operator(model)
        self.hidden: tuple[int, ...] = ()
        """Pool indices hidden (parked) in the last :meth:`render`."""

    # -- what the picture changes ------------------------------------------------
    def set_safety_mode(self, mode: str | None) -> None:
        """Colour the shared zone for the safety ``mode`` (:func:`zone_rgba`) from the next frame on."""
        rgba = zone_rgba(mode)
        self.safety_mode = mode
        if self._zone is not None:
            self.model.geom_rgba[self._zone] = self._zone_own if mode is None else rgba

    def _find_pool(self, model) -> None:
        """The pool's products (:func:`twin.cell.names.pool_prefix`): per product the base part's
        free joint (the first of its free joints) and every geom of its parts."""
        from twin.cell import names

        qadr, geoms = [], []
        free = [j for j in range(model.njnt) if model.jnt_type[j] == 0]  # mjJNT_FREE
        named_geoms = [(g, model.geom(g).name) for g in range(model.ngeom)]
        for k in range(1000):
            prefix = names.pool_prefix(k)
            joints = [j for j in free if model.joint(j).name.startswith(prefix)]
            own = [g for g, name in named_geoms if name.startswith(prefix)]
            if not joints or not own:
                break
            qadr.append(int(model.jnt_qposadr[joints[0]]))
            geoms.append(own)
        width = min((len(g) for g in geoms), default=0)
        self._pool_q = np.array(qadr, dtype=int)
        self._pool_geoms = np.array([g[:width] for g in geoms], dtype=int).reshape(-1, width)
        self._park = model.qpos0[self._pool_q[:, None] + np.arange(3)] if qadr else np.zeros((0, 3))
        self._pool_alpha = model.geom_rgba[self._pool_geoms, 3].copy()

    def parked(self, data: mujoco.MjData) -> np.ndarray:
        """Whether each pool product is in its parking spot in ``data`` (bool (pool size,)):
        its housing within :data:`PARK_TOL_M` of where the model's ``qpos0`` parks it."""
        if not len(self._pool_q):
            return np.zeros(0, dtype=bool)
        pos = data.qpos[self._pool_q[:, None] + np.arange(3)]
        return np.einsum("ij,ij->i", pos - self._park, pos - self._park) < PARK_TOL_M ** 2

    def _find_operator(self, model) -> None:
        """The operator's mocap bodies and their build pose, if the model has the operator."""
        import mujoco

        from twin.human.motion import BODY, SEGMENTS, TORSO

        self._mujoco = mujoco
        self._mocap = None
        self._rest = self._scratch = None  # made on first need (a still), not for every video frame
        try:
            bodies = [model.body(n).id for n in (BODY, TORSO, *SEGMENTS)]
        except KeyError:
            return
        mocap = model.body_mocapid[bodies]
        if (mocap < 0).any():
            return
        self._mocap = mocap
        self._build_pos = model.body_pos[bodies].copy()
        self._build_quat = model.body_quat[bodies].copy()

    def _unposed(self, data: mujoco.MjData) -> bool:
        """The operator in ``data`` is at the model's build pose (never posed)."""
        return (self._mocap is not None
                and np.array_equal(data.mocap_quat[self._mocap], self._build_quat)
                and np.array_equal(data.mocap_pos[self._mocap], self._build_pos))

    def _at_rest(self, data: mujoco.MjData) -> mujoco.MjData:
        """A scratch copy of ``data``'s positions with the operator at rest, kinematics done."""
        mujoco = self._mujoco
        if self._rest is None:
            from twin.config import HumanMotion
            from twin.human.motion import OperatorMotion

            self._rest = OperatorMotion(self.model, HumanMotion())  # no cycle: always at rest
            self._scratch = mujoco.MjData(self.model)
        d = self._scratch
        d.qpos[:] = data.qpos
        d.mocap_pos[:] = data.mocap_pos
        d.mocap_quat[:] = data.mocap_quat
        d.time = data.time
        self._rest.apply(d, 0.0)
        mujoco.mj_kinematics(self.model, d)
        mujoco.mj_camlight(self.model, d)
        return d

    # -- frames ------------------------------------------------------------------
    def render(self, data: mujoco.MjData, camera: str,
               overlay: Callable[[mujoco.MjvScene], object] | None = None) -> np.ndarray:
        """The frame of ``data`` from ``camera``; ``overlay(scene)``, if given, adds its own
        geoms to the scene after ``update_scene`` (``scene.geoms[scene.ngeom]``, up to
        ``scene.maxgeom``; the glue bead of :mod:`twin.render.bead`). Parked pool products
        are not drawn; an operator never posed is drawn at rest (``data`` is not changed)."""
        r = self._renderer
        parked = self.parked(data)
        self.model.geom_rgba[self._pool_geoms, 3] = np.where(parked[:, None], 0.0, self._pool_alpha)
        self.hidden = tuple(int(k) for k in np.flatnonzero(parked))
        if self._unposed(data):
            data = self._at_rest(data)
        r.update_scene(data, camera)
        r.scene.flags[self._shadow] = self.settings.shadows
        r.scene.flags[self._reflection] = self.settings.reflections
        if overlay is not None:
            overlay(r.scene)
        return r.render()

    @property
    def scene(self) -> mujoco.MjvScene:
        """The scene of the last :meth:`render` (its geoms, user geoms included)."""
        return self._renderer.scene

    def close(self) -> None:
        self._renderer.close()


def _geom_id(model, name: str) -> int | None:
    try:
        return int(model.geom(name).id)
    except KeyError:
        return None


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
