"""Robot backends: run one robot cycle at a speed factor and report what happened."""

from twin.robot.physics import PhysicsCell, check_speed_factor
from twin.robot.report import CycleReport, Operation

__all__ = ["PhysicsCell", "check_speed_factor", "CycleReport", "Operation"]
