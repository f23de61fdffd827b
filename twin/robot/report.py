"""What a robot backend reports about one cycle."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Operation", "CycleReport"]


@dataclass(frozen=True)
class Operation:
    """One operation of a robot cycle and how long the physics took for it [s]."""

    name: str
    duration_s: float


@dataclass(frozen=True)
class CycleReport:
    """One robot cycle.

    Attributes:
        speed_factor: the SF the cycle ran at.
        operations: the operations in order, with durations [s]; they add up to
            ``cycle_time_s``. A scrapped cycle ends with ``recover``.
        delivered: the product reached its buffer slot, joined.
        scrapped: the product was lost (slipped, fell, failed to seat); never
            also delivered.
        slot: the buffer slot the product went to, or None if scrapped.
        fault: what went wrong, for a scrapped cycle.
    """

    speed_factor: float
    operations: tuple[Operation, ...]
    delivered: bool
    scrapped: bool
    slot: int | None
    fault: str | None = None

    @property
    def cycle_time_s(self) -> float:
        """Working time of the cycle [s]: the sum of its operations."""
        return float(sum(op.duration_s for op in self.operations))

    def to_json(self) -> dict:
        """The cycle as the ``twin cycle --json`` schema gives it."""
        out = {
            "cycle_time_s": self.cycle_time_s,
            "operations": [{"name": op.name, "duration_s": op.duration_s} for op in self.operations],
            "delivered": self.delivered,
            "scrapped": self.scrapped,
            "slot": self.slot if self.slot is not None else -1,
        }
        if self.fault:
            out["fault"] = self.fault
        return out
