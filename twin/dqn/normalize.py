"""Progressive min-max normalisation of observations (the paper's, §3).

The running minimum and maximum of every feature are updated with each new
raw observation; observations are scaled to [0, 1] with the *current* bounds
when they are used. The replay memory stores raw observations, so when a new
minimum or maximum appears, everything in it is re-normalised for free.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

__all__ = ["MinMaxNormalizer"]


class MinMaxNormalizer:
    """Running min-max scaling of (dim,) feature vectors to [0, 1]."""

    def __init__(self, dim: int) -> None:
        self.low = np.full(dim, np.inf)
        self.high = np.full(dim, -np.inf)

    def update(self, x: npt.ArrayLike) -> None:
        """Widen the bounds to include raw observation ``x`` (dim,)."""
        np.minimum(self.low, x, out=self.low)
        np.maximum(self.high, x, out=self.high)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """``x`` (..., dim) scaled to [0, 1]; a feature seen at one value only maps to 0."""
        span = self.high - self.low
        span = np.where(span > 0, span, 1.0)
        return np.clip((x - self.low) / span, 0.0, 1.0)

    def state(self) -> dict:
        return {"low": self.low.copy(), "high": self.high.copy()}

    def load(self, state: dict) -> None:
        self.low = np.asarray(state["low"], dtype=float).copy()
        self.high = np.asarray(state["high"], dtype=float).copy()
