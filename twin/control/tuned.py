"""A tuned feedback controller's folder as a controller: ``controller.toml``, loaded and checked.

``twin tune feedback`` (:mod:`twin.experiments.tuning`) writes the folder; this module reads
it. ``feedback-tuned`` names the shipped one, ``policies/feedback-tuned``.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from twin.errors import TwinError

__all__ = ["CONTROLLER_FILE", "SHIPPED", "is_tuned", "tuned_feedback_controller"]

CONTROLLER_FILE = "controller.toml"
SHIPPED = Path(__file__).resolve().parents[2] / "policies" / "feedback-tuned"
"""The shipped tuned feedback controller, named ``feedback-tuned``."""


def is_tuned(spec: str) -> bool:
    """A spec that is a folder holding a tuned controller's ``controller.toml``."""
    return (Path(spec) / CONTROLLER_FILE).is_file()


def _load(folder: Path, cfg):
    from twin.config import config_from_dict, config_to_dict

    path = Path(folder) / CONTROLLER_FILE
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise TwinError(f"tuned controller {path} does not load ({' '.join(str(exc).split())}); restore it or tune "
                        "again with `twin tune feedback`") from None
    if data.get("kind") != "feedback" or not isinstance(data.get("feedback"), dict):
        raise TwinError(f"tuned controller {path} has no kind = \"feedback\" with a [feedback] table; tune again with "
                        "`twin tune feedback`")
    merged = config_to_dict(cfg)
    merged["feedback"] = {**merged["feedback"], **data["feedback"]}
    return config_from_dict(merged, str(path))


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
