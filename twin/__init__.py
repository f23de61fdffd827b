"""twin: a physical digital twin of a human-robot manufacturing cell.

Importing ``twin`` is cheap: it sets the offscreen GL default and nothing else. The
Gymnasium ids are registered by ``import twin.env``; the controller kinds live in
:mod:`twin.control.registry`.
"""

import os

# Offscreen rendering through EGL unless the user chose another GL backend; this
# must happen before anything imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")

from twin.errors import TwinError  # noqa: E402

__all__ = ["TwinError", "__version__"]
__version__ = "0.1.0"
