"""``twin render --still``: one PNG of the cell mid-routine."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from twin.render.renderer import STILL, OffscreenRenderer, save_png

__all__ = ["render_still", "STILL_CYCLES"]

STILL_CYCLES = 4
"""Cycles run before the still: four products in the buffer, the fifth in the cell."""


def render_still(out: Path, width: int, height: int, camera: str, seed: int, cfg=None) -> Path:
    """Run :data:`STILL_CYCLES` cycles at SF 1 from ``seed`` in the cell of ``cfg`` (default: the
    default config's), begin one more, and write the cell seen from ``camera`` as a
    ``width`` x ``height`` PNG to ``out``."""
    from twin.config import config_cell, load_config, motion_params
    from twin.robot.physics import PhysicsCell

    cfg = cfg or load_config()
    spec = config_cell(cfg)
    cell = PhysicsCell(params=motion_params(cfg, spec), energy=cfg.energy, process=cfg.process, cell=spec)
    rng = np.random.default_rng(seed)
    for slot in range(min(STILL_CYCLES, spec.buffer.slots - 1)):
        cell.run_cycle(1.0, rng, slot)
    cell.begin_cycle(1.0, rng)
    renderer = OffscreenRenderer(cell.model, width, height, STILL)
    try:
        img = renderer.render(cell.data, camera)
    finally:
        renderer.close()
    return save_png(out, img)
