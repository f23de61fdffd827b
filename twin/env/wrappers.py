"""The observation scaling that the library learners train and act on, as a public Gymnasium wrapper.

``twin train --algo sb3-*`` feeds SB3 ``clip(raw / obs_scale, 0, 10)``
(:func:`twin.dqn.mlp.obs_scale`: times by ``rl.time_unit_s``, the buffer by its capacity, the
weekday by 4, the shift by 2, seconds to a break or since a stoppage by an hour), and the
exported policies (``policies/sb3-*``) scale their input the same way. Wrapping an id in
:class:`ScaledObservation` gives any ``obs -> action`` learner that input::

    env = twin.env.ScaledObservation(gymnasium.make("twin/RealisticTargets-v2"))
"""

from __future__ import annotations

import gymnasium
import numpy as np

__all__ = ["ScaledObservation"]


class ScaledObservation(gymnasium.ObservationWrapper):
    """A twin environment's observation scaled as the library learners see it: float32 in
    ``0 .. twin.dqn.mlp.OBS_CLIP`` (10), each value ``clip(raw / scale, 0, 10)``.

    Args:
        env: a twin Gymnasium environment (``gymnasium.make("twin/...")`` or a
            :class:`twin.env.envs.GymWorkCell`), wrapped or not.

    :attr:`scale` is the divisor of each observation (n_obs,) in the environment's layout.
    """

    def __init__(self, env: gymnasium.Env) -> None:
        from twin.dqn.mlp import OBS_CLIP, obs_scale
        from twin.errors import TwinError

        super().__init__(env)
        mdp = getattr(env.unwrapped, "mdp", None)
        if mdp is None:
            raise TwinError(f"ScaledObservation wraps a twin environment (twin.env.envs.GymWorkCell), got "
                            f"{type(env.unwrapped).__name__}")
        self.scale = obs_scale(mdp.cfg, mdp.names)
        self.observation_space = gymnasium.spaces.Box(0.0, OBS_CLIP, (len(self.scale),), np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        from twin.dqn.mlp import scale_obs

        return scale_obs(observation, self.scale).astype(np.float32)
