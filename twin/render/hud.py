"""The head-up display drawn over each video frame (OpenCV)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["HudState", "draw_hud", "draw_progress"]


@dataclass(frozen=True)
class HudState:
    """What the HUD shows at one instant."""

    t: float
    """Line time [s]."""
    weekday: str
    shift: str
    operator: int
    speed_factor: float
    robot_ct: float | None
    """Last completed robot cycle time [s]."""
    human_ct: float | None
    """Last completed human cycle time [s]."""
    buffer: int
    capacity: int
    robot_idle: float
    """Cumulative robot idle (blocked) [s]."""
    human_idle: float
    """Cumulative human idle (starved) [s]."""
    title: str = ""


def _clock(t: float) -> str:
    day, rest = divmod(int(t), 86400)
    h, rest = divmod(rest, 3600)
    m, s = divmod(rest, 60)
    return f"day {day + 1} {h:02d}:{m:02d}:{s:02d}"


def draw_hud(img: np.ndarray, s: HudState) -> np.ndarray:
    """Draw the HUD onto ``img`` (H, W, 3) RGB uint8 in place; returns it."""
    h, w = img.shape[:2]
    scale = max(0.35, min(w, h) / 900.0)
    lines = [
        s.title or "twin",
        f"{_clock(s.t)}  {s.weekday} {s.shift}  operator {s.operator}",
        f"SF {s.speed_factor:.2f}   robot CT {s.robot_ct:.1f} s" if s.robot_ct is not None
        else f"SF {s.speed_factor:.2f}   robot CT -",
        f"human CT {s.human_ct:.1f} s" if s.human_ct is not None else "human CT -",
        f"buffer {s.buffer}/{s.capacity}",
        f"idle robot {s.robot_idle:.0f} s  human {s.human_idle:.0f} s",
    ]
    line_h = int(26 * scale) + 4
    box_w = int(w * 0.46)
    overlay = img[4 : 8 + line_h * len(lines), 4 : 4 + box_w]
    overlay[:] = (overlay * 0.45).astype(np.uint8)
    for k, text in enumerate(lines):
        y = 4 + line_h * (k + 1) - 4
        cv2.putText(img, text, (10, y), cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale, (255, 255, 255), 1, cv2.LINE_AA)
    # buffer gauge
    gx, gy, gw, gh = 10, 8 + line_h * len(lines) + 4, int(box_w * 0.6), int(10 * scale) + 4
    cv2.rectangle(img, (gx, gy), (gx + gw, gy + gh), (255, 255, 255), 1)
    fill = int(gw * s.buffer / max(s.capacity, 1))
    cv2.rectangle(img, (gx + 1, gy + 1), (gx + max(fill - 1, 1), gy + gh - 1), (60, 200, 90), -1)
    return img


def draw_progress(img: np.ndarray, center: tuple[float, float], fraction: float | None) -> np.ndarray:
    """A progress bar of the human's current product over the station (fraction 0..1,
    or None when the operator is starved, drawn as a red 'waiting' mark)."""
    h, w = img.shape[:2]
    bw, bh = max(40, w // 12), max(6, h // 60)
    x0, y0 = int(center[0] - bw / 2), int(center[1] - 3 * bh)
    if not (0 <= x0 < w - bw and 0 <= y0 < h - bh):
        return img
    cv2.rectangle(img, (x0, y0), (x0 + bw, y0 + bh), (255, 255, 255), 1)
    if fraction is None:
        cv2.putText(img, "waiting", (x0, y0 - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 80, 80), 1, cv2.LINE_AA)
    else:
        cv2.rectangle(img, (x0 + 1, y0 + 1), (x0 + 1 + int((bw - 2) * fraction), y0 + bh - 1), (255, 200, 40), -1)
    return img
