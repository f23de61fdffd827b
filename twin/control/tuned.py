"""A tuned feedback controller's folder as a controller: ``controller.toml``, loaded and checked.

``twin tune feedback`` (:mod:`twin.experiments.tuning`) writes the folder; this module reads
it. ``feedback-tuned`` names the shipped one, ``policies/feedback-tuned``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from twin.errors import TwinError

__all__ = ["CONTROLLER_FILE", "SHIPPED", "TUNED_ON_KEYS", "is_tuned", "tuned_feedback_controller"]

CONTROLLER_FILE = "controller.toml"
SHIPPED = Path(__file__).resolve().parents[2] / "policies" / "feedback-tuned"
"""The shipped tuned feedback controller, named ``feedback-tuned``."""


TUNED_ON_KEYS = ("config", "cell", "backend", "seeds", "weeks", "cost_per_good_product", "good_products", "idle_s")
"""The keys of ``[tuned_on]``: what the controller was tuned on, and its score there."""
MAX_CONTROLLER_BYTES = 64 * 1024
"""Largest ``controller.toml`` read [bytes]; a tuned one is a few hundred bytes."""


def is_tuned(spec: str) -> bool:
    """A spec that is a folder holding a ``controller.toml`` (a tuned controller's; its
    contents are checked when it is built)."""
    return (Path(spec) / CONTROLLER_FILE).exists()


def _load(folder: Path, cfg):
    """``cfg`` with the tuned ``[feedback]`` keys of ``folder/controller.toml``, every key checked:
    nothing unknown at any level, a non-empty ``[feedback]`` of config keys within their bounds,
    and buffer targets the cell's buffer can hold."""
    from twin.config import config_from_dict, config_to_dict

    path = Path(folder) / CONTROLLER_FILE
    fix = "tune again with `twin tune feedback`"
    if not path.is_file():
        raise TwinError(f"tuned controller {path} is not a file; {fix}")
    if path.stat().st_size > MAX_CONTROLLER_BYTES:
        raise TwinError(f"tuned controller {path} is {path.stat().st_size} bytes, more than a controller.toml can "
                        f"be ({MAX_CONTROLLER_BYTES}); {fix}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise TwinError(f"tuned controller {path} does not load ({' '.join(str(exc).split())}); restore it or "
                        f"{fix}") from None
    unknown = sorted(set(data) - {"kind", "feedback", "tuned_on"})
    if unknown:
        raise TwinError(f"tuned controller {path}: {unknown[0]} is not a key of a controller.toml (kind, feedback, "
                        f"tuned_on); delete it or {fix}")
    if data.get("kind") != "feedback" or not isinstance(data.get("feedback"), dict):
        raise TwinError(f"tuned controller {path} has no kind = \"feedback\" with a [feedback] table; {fix}")
    if not data["feedback"]:
        raise TwinError(f"tuned controller {path}: its [feedback] table is empty, so it tunes nothing; {fix}")
    tuned_on = data.get("tuned_on", {})
    if not isinstance(tuned_on, dict) or sorted(set(tuned_on) - set(TUNED_ON_KEYS)):
        extra = sorted(set(tuned_on) - set(TUNED_ON_KEYS)) if isinstance(tuned_on, dict) else ["(not a table)"]
        raise TwinError(f"tuned controller {path}: tuned_on.{extra[0]} is not a key of [tuned_on] "
                        f"({', '.join(TUNED_ON_KEYS)}); delete it or {fix}")
    merged = config_to_dict(cfg)
    merged["feedback"] = {**merged["feedback"], **data["feedback"]}
    tuned = config_from_dict(merged, str(path))
    capacity = tuned.line.buffer_capacity
    for key in ("buffer_target", "break_target"):
        value = getattr(tuned.feedback, key)
        if key in data["feedback"] and value > capacity:
            raise TwinError(f"tuned controller {path}: feedback.{key} = {value:g} products is more than the buffer's "
                            f"{capacity} (line.buffer_capacity); {fix} for this line")
    return tuned


def tuned_feedback_controller(spec: str, cfg, cycle_times):
    """The registry's builder for a tuned folder (or ``feedback-tuned``, the shipped one)."""
    from twin.control.controllers import FeedbackController

    folder = SHIPPED if spec == "feedback-tuned" else Path(spec)
    if spec == "feedback-tuned" and not is_tuned(str(folder)):
        raise TwinError(f"the shipped tuned controller {folder / CONTROLLER_FILE} is missing; restore it with "
                        "`git checkout -- policies/feedback-tuned`")
    controller = FeedbackController(_load(folder, cfg), cycle_times)
    controller.name = "feedback-tuned" if spec == "feedback-tuned" else Path(spec).name
    return controller
