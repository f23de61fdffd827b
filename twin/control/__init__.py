"""Controllers that choose the speed factor: static, feedback (and learned, in twin.rl)."""

from twin.control.controllers import CONTROLLERS, FeedbackController, StaticController
from twin.control.factory import make_controller

__all__ = ["CONTROLLERS", "FeedbackController", "StaticController", "make_controller"]
