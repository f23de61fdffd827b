"""twin: a physical digital twin of a human-robot manufacturing cell."""

from twin.errors import TwinError

__all__ = ["TwinError", "__version__"]
__version__ = "0.1.0"
