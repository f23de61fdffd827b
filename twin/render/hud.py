"""The head-up display drawn over each video frame (OpenCV).

Line time, shift and operator, speed factor, the last cycle times, the buffer,
the safety mode (the colour of the shared zone in the picture), the idle times,
the robot cell's energy so far and its defects so far (the
robot cycles the line has booked, i.e. ended, by the frame's time), and a gauge
of the buffer. :func:`hud_lines` gives the text, :func:`draw_hud` draws it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["HudState", "defects_text", "draw_hud", "draw_progress", "energy_text", "hud_lines"]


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
    energy_j: float = 0.0
    """The robot cell's electrical energy so far [J]: the line's booked robot cycles (blocked waits included)."""
    defects: tuple[tuple[str, int], ...] = ()
    """Defective or lost products so far per defect class: (class, count) pairs, in
    :data:`twin.robot.quality.DEFECT_CLASSES` order; a product may count in two classes."""
    scrapped: int = 0
    """Scrapped robot cycles so far (products rejected or lost)."""
    safety: str = "off"
    """The safety mode of the arm near the operator (``safety.mode``: ``ssm``, ``reduced_zone`` or ``off``)."""
    wall_s: float | None = None
    """The plant's wall clock [s after midnight of the working day's date]
    (:meth:`twin.human.calendar.Calendar.wall_clock_s`); None: the line time's own hours."""
    day: int | None = None
    """The working day, 0-based (with ``wall_s``)."""


_SHORT = {"glue_width": "width", "glue_offset": "offset", "join_force": "force"}
"""HUD names of the defect classes that have long names."""


def energy_text(energy_j: float) -> str:
    """``energy 12.3 Wh`` (``kWh`` from 1 kWh on) for ``energy_j`` [J]."""
    wh = energy_j / 3600.0
    return f"energy {wh / 1000.0:.2f} kWh" if wh >= 1000.0 else f"energy {wh:.1f} Wh"


def defects_text(scrapped: int, defects: tuple[tuple[str, int], ...]) -> str:
    """``defects 3: width 2, drop 1`` (scrapped products, then the count per class), or ``defects 0``."""
    found = ", ".join(f"{_SHORT.get(c, c)} {n}" for c, n in defects if n)
    return f"defects {scrapped}: {found}" if found else f"defects {scrapped}"


def _clock(t: float, wall_s: float | None = None, working_day: int | None = None) -> str:
    day, rest = divmod(int(t), 86400)
    if wall_s is not None and working_day is not None:
        day, rest = working_day, int(wall_s) % 86400
    h, rest = divmod(rest, 3600)
    m, s = divmod(rest, 60)
    return f"day {day + 1} {h:02d}:{m:02d}:{s:02d}"


def hud_lines(s: HudState) -> list[str]:
    """The HUD's lines of text, top to bottom."""
    return [
        s.title or "twin",
        f"{_clock(s.t, s.wall_s, s.day)}  {s.weekday} {s.shift}  operator {s.operator}",
        f"SF {s.speed_factor:.2f}   robot CT {s.robot_ct:.1f} s" if s.robot_ct is not None
        else f"SF {s.speed_factor:.2f}   robot CT -",
        f"human CT {s.human_ct:.1f} s" if s.human_ct is not None else "human CT -",
        f"buffer {s.buffer}/{s.capacity}",
        f"safety: {s.safety}",
        f"idle robot {s.robot_idle:.0f} s  human {s.human_idle:.0f} s",
        energy_text(s.energy_j),
        defects_text(s.scrapped, s.defects),
    ]


def draw_hud(img: np.ndarray, s: HudState) -> np.ndarray:
    """Draw the HUD (:func:`hud_lines`) onto ``img`` (H, W, 3) RGB uint8 in place; returns it.
    The box is 46% of the width, or as wide as its longest line (up to the image's width)."""
    h, w = img.shape[:2]
    scale = max(0.35, min(w, h) / 900.0)
    lines = hud_lines(s)
    font, size = cv2.FONT_HERSHEY_SIMPLEX, 0.6 * scale
    line_h = int(26 * scale) + 4
    text_w = max(cv2.getTextSize(text, font, size, 1)[0][0] for text in lines)
    box_w = min(max(int(w * 0.46), text_w + 12), w - 8)
    overlay = img[4 : 8 + line_h * len(lines), 4 : 4 + box_w]
    overlay[:] = (overlay * 0.45).astype(np.uint8)
    for k, text in enumerate(lines):
        y = 4 + line_h * (k + 1) - 4
        colour = (255, 120, 100) if k == len(lines) - 1 and s.scrapped else (255, 255, 255)
        cv2.putText(img, text, (10, y), font, size, colour, 1, cv2.LINE_AA)
    # buffer gauge
    gx, gy, gw, gh = 10, 8 + line_h * len(lines) + 4, int(min(box_w, w * 0.46) * 0.6), int(10 * scale) + 4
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
