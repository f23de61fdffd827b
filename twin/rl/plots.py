"""Figures of training and evaluation (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from twin.io import atomic_path  # noqa: E402

__all__ = ["save_figure", "training_curves"]


def save_figure(fig, path: Path) -> None:
    """Save atomically (:mod:`twin.io`) and close, also when saving fails."""
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches="tight")
    finally:
        plt.close(fig)


def training_curves(rows: list[dict], path: Path, title: str = "") -> None:
    """The paper's Fig. 6 panels: score, products and idle time per episode."""
    ep = [r["episode"] for r in rows]
    fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    axes[0].plot(ep, [r["score"] for r in rows], lw=1)
    axes[0].set_ylabel("score")
    axes[1].plot(ep, [r["products"] for r in rows], lw=1, color="tab:green")
    axes[1].set_ylabel("products")
    axes[2].plot(ep, [r["robot_idle_s"] for r in rows], lw=1, label="robot")
    axes[2].plot(ep, [r["human_idle_s"] for r in rows], lw=1, label="human")
    axes[2].set_ylabel("idle [s]")
    axes[2].set_xlabel("episode")
    axes[2].legend()
    if title:
        axes[0].set_title(title)
    save_figure(fig, path)
