"""twin: a physical digital twin of a human-robot manufacturing cell."""

import os

# Offscreen rendering through EGL unless the user chose another GL backend; this
# must happen before anything imports mujoco.
os.environ.setdefault("MUJOCO_GL", "egl")

from twin.errors import TwinError

__all__ = ["TwinError", "__version__"]
__version__ = "0.1.0"


def _register_envs() -> None:
    import gymnasium

    if "twin/WorkCell-v0" not in gymnasium.registry:
        gymnasium.register(id="twin/WorkCell-v0", entry_point="twin.env.envs:GymWorkCell")



def _register_controllers() -> None:
    # A trained DQN policy is the controller kind named by a path; torch is
    # imported only when one is built.
    from twin.control.registry import is_path, register_controller

    # The tuned feedback controller by name (the shipped one) or by its folder, before
    # the DQN policy kind, which matches any existing path.
    from twin.control.tuning import is_tuned

    register_controller("feedback-tuned", "twin.control.tuning:tuned_feedback_controller", matches=is_tuned)
    register_controller("policy", "twin.dqn.policy:policy_controller", matches=is_path)


_register_envs()
_register_controllers()
