"""The one matplotlib setup of the twin: a headless backend and atomic figure files.

Every figure (training curves, evaluation, studies, validation overlays) is
drawn with this module's ``plt`` and written with :func:`save_figure`.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed, and none is wanted on a server
import matplotlib.pyplot as plt  # noqa: E402

from twin.io import atomic_path  # noqa: E402

__all__ = ["plt", "save_figure"]


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Save ``fig`` to ``path`` atomically (:mod:`twin.io`) and close it, also when saving fails."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)
