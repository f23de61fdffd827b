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

__all__ = ["plt", "save_figure", "draw_sf_buffer"]


def save_figure(fig, path: Path, dpi: int = 110) -> None:
    """Save ``fig`` to ``path`` atomically (:mod:`twin.io`) and close it, also when saving fails."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=dpi, bbox_inches="tight")
    finally:
        plt.close(fig)


def draw_sf_buffer(axes, traces: dict, breaks=()) -> None:
    """The robot's speed factor on ``axes[0]`` and the buffer level on ``axes[1]`` against
    time [h], one line per trace (name -> ``Line.trace``), each scheduled break (start,
    length) [s] shaded."""
    for name, trace in traces.items():
        robot = [r for r in trace if r.station == "robot"]
        rows = sorted(trace, key=lambda r: r.t_end_s)
        axes[0].step([r.t_start_s / 3600 for r in robot], [r.speed_factor for r in robot], where="post", label=name)
        axes[1].step([r.t_end_s / 3600 for r in rows], [r.buffer_after for r in rows], where="post", label=name)
    for start, length in breaks:
        for ax in axes:
            ax.axvspan(start / 3600, (start + length) / 3600, color="0.85", lw=0)
    axes[0].set_ylabel("speed factor")
    axes[1].set_ylabel("buffer [products]")
