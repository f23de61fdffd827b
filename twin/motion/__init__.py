"""Motion: mink IK, time scaling by the speed factor, and the cell's routine."""

from twin.motion.ik import ArmIK
from twin.motion.profile import JointPath, duration, sample
from twin.motion.routine import OPERATIONS, MotionParams, Routine

__all__ = ["ArmIK", "JointPath", "duration", "sample", "OPERATIONS", "MotionParams", "Routine"]
