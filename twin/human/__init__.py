"""The human side: operator profiles (config data), the shift calendar, eq. 4."""

from twin.human.calendar import Calendar, ShiftSlot, rotate_order
from twin.human.station import HumanStation, eq4_cycle_time

__all__ = ["Calendar", "ShiftSlot", "rotate_order", "HumanStation", "eq4_cycle_time"]
