"""Figures of training (the paper's Fig. 6), drawn with :mod:`twin.plotting`."""

from __future__ import annotations

from pathlib import Path

from twin.plotting import plt, save_figure

__all__ = ["training_curves"]


def training_curves(rows: list[dict], path: Path, title: str = "") -> None:
    """The paper's Fig. 6 panels: score, products and idle time per episode, and a fourth:
    the defects (scrapped products) per episode (empty cells of old checkpoints left out)."""
    ep = [r["episode"] for r in rows]
    fig, axes = plt.subplots(4, 1, figsize=(7, 9.5), sharex=True)
    axes[0].plot(ep, [r["score"] for r in rows], lw=1)
    axes[0].set_ylabel("score")
    axes[1].plot(ep, [r["products"] for r in rows], lw=1, color="tab:green")
    axes[1].set_ylabel("products")
    axes[2].plot(ep, [r["robot_idle_s"] for r in rows], lw=1, label="robot")
    axes[2].plot(ep, [r["human_idle_s"] for r in rows], lw=1, label="human")
    axes[2].set_ylabel("idle [s]")
    axes[2].legend()
    known = [(r["episode"], r["defects"]) for r in rows if r.get("defects") is not None]
    axes[3].plot([e for e, _ in known], [d for _, d in known], lw=1, color="tab:red")
    axes[3].set_ylabel("defects (scrapped)")
    axes[3].set_xlabel("episode")
    if title:
        axes[0].set_title(title)
    save_figure(fig, path)
