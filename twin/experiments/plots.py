"""Figures of training (the paper's Fig. 6), drawn with :mod:`twin.plotting`."""

from __future__ import annotations

from pathlib import Path

from twin.plotting import plt, save_figure

__all__ = ["training_curves"]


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
