"""Motion: mink IK, time scaling by the speed factor, and the cell's routine.

The names below are imported on first use, so that ``twin.motion.params`` (the
routine's parameters, which the config reads) loads without MuJoCo or mink.
"""

from __future__ import annotations

import importlib

__all__ = ["ArmIK", "JointPath", "duration", "sample", "OPERATIONS", "MotionParams", "Routine"]

_HOME = {
    "ArmIK": "twin.motion.ik",
    "JointPath": "twin.motion.profile",
    "duration": "twin.motion.profile",
    "sample": "twin.motion.profile",
    "OPERATIONS": "twin.motion.routine",
    "MotionParams": "twin.motion.params",
    "Routine": "twin.motion.routine",
}


def __getattr__(name: str):
    if name in _HOME:
        return getattr(importlib.import_module(_HOME[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
