"""Controllers that choose the speed factor: static, feedback (and learned, in twin.rl)."""

from twin.control.controllers import CONTROLLERS, FeedbackController, StaticController

__all__ = ["CONTROLLERS", "FeedbackController", "StaticController"]
