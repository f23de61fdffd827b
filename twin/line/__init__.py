"""The event simulation of the line: robot -> buffer -> human."""

from twin.line.report import line_report
from twin.line.sim import TRACE_HEADER, CycleOutcome, Line, Observation, TraceRow, write_trace

__all__ = ["Line", "Observation", "CycleOutcome", "TraceRow", "TRACE_HEADER", "write_trace", "line_report"]
