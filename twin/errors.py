"""The one exception root of the twin.

Every error a user can cause (a bad speed factor, a missing MJCF, a bad config)
is a :class:`TwinError` whose message says what was expected, what was got and
how to fix it. The CLI prints it as one line and exits with status 2.
"""

from __future__ import annotations

__all__ = ["TwinError"]


class TwinError(Exception):
    """A user-facing error; its message is a complete one-line explanation."""
