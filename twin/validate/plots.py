"""Histogram and CDF overlays of real and twin cycle times (and energies per cycle)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_validation", "PLOT_FILES"]

PLOT_FILES = ("validate_*.png",)
"""The figures ``twin validate --plots`` writes (one per station); a folder holding any is refused
unless --force."""


def plot_validation(samples: dict, directory: Path) -> list[Path]:
    """One PNG per station in ``directory``: histograms and CDFs of the real and
    twin cycle times [s]; ``samples`` maps a station to (real (n,), twin (m,)), or to
    (real, twin, axis label) for other quantities (the robot's energy per cycle [Wh])."""
    from twin.plotting import plt, save_figure

    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, (real, twin, *extra) in samples.items():
        xlabel = extra[0] if extra else "cycle time [s]"
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
        lo, hi = np.percentile(np.concatenate([real, twin]), [0.5, 99.5])
        if not hi > lo:  # all values (nearly) equal: a bin range of +-0.5 around them
            lo, hi = lo - 0.5, hi + 0.5
        bins = np.linspace(lo, hi, 60)
        axes[0].hist(real, bins, alpha=0.55, density=True, label="real")
        axes[0].hist(twin, bins, alpha=0.55, density=True, label="twin")
        axes[0].set_xlabel(xlabel)
        axes[0].legend()
        for x, label in ((real, "real"), (twin, "twin")):
            s = np.sort(x)
            axes[1].plot(s, np.arange(1, len(s) + 1) / len(s), label=label)
        axes[1].set_xlabel(xlabel)
        axes[1].set_ylabel("CDF")
        axes[0].set_title(name)
        path = directory / f"validate_{name}.png"
        save_figure(fig, path)
        paths.append(path)
    return paths
