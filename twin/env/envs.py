"""Standard interfaces to the MDP: a ``dm_env.Environment`` and a ``gymnasium.Env``.

``import twin`` registers the Gymnasium one as ``twin/WorkCell-v0``::

    env = gymnasium.make("twin/WorkCell-v0", backend="calibrated")

Both wrap :class:`~twin.env.mdp.WorkCellMDP` (see it for the observation, the
actions, the rewards and the episodes) and stay picklable.

The end of a day is a time limit, not a terminal state: the line would go on.
Gymnasium's ``step`` returns ``terminated=False, truncated=True`` there, and
dm_env's a LAST step with discount 1 (:func:`dm_env.truncation`), so that
learners bootstrap from the last observation, as ``twin train`` does.
Gymnasium's ``step`` after the end (or before the first ``reset``) raises
:class:`~twin.env.mdp.EpisodeOver`; dm_env's starts the next episode, as the
``dm_env.Environment`` interface requires.
"""

from __future__ import annotations

from pathlib import Path

import dm_env
import gymnasium
import numpy as np
from dm_env import specs

from twin.config import TwinConfig, load_config
from twin.robot.backends import make_backend
from twin.env.mdp import WorkCellMDP, n_actions, reward_range
from twin.errors import check_seed

__all__ = ["GymWorkCell", "DmWorkCell", "OBS_HIGH"]

OBS_HIGH = np.array([1e4, 1e5, 1e4, 1e5, 1e5, 3.0, 100.0, 1.0, 4.0, 2.0])
"""Upper bounds (10,) of the observation: times [s], SF, products, fractions, indices."""
NEXT_BREAK_HIGH = 1e7
"""Upper bound of ``next_break_s`` [s] (a run of 260 working days is 2.2e7 s; beyond a
break-free run's first 116 days the value is clipped)."""


def obs_high(mdp: WorkCellMDP) -> np.ndarray:
    """The observation space's upper bounds for the MDP's layout."""
    return OBS_HIGH if len(mdp.names) == len(OBS_HIGH) else np.append(OBS_HIGH, NEXT_BREAK_HIGH)


def _make_mdp(config: TwinConfig | str | Path | None, backend: str, seed: int) -> WorkCellMDP:
    cfg = config if isinstance(config, TwinConfig) else load_config(config)
    return WorkCellMDP(cfg, make_backend(backend, cfg), check_seed(seed, "seed"))


class GymWorkCell(gymnasium.Env):
    """The robot cell's speed-factor MDP as a Gymnasium environment.

    Args:
        config: a TwinConfig, the path of a TOML config, or None for the defaults.
        backend: "calibrated" (fast) or "physics" (MuJoCo every cycle).
        seed: default seed of the episodes' randomness.
    """

    metadata = {"render_modes": []}

    def __init__(self, config: TwinConfig | str | Path | None = None, backend: str = "calibrated",
                 seed: int = 0) -> None:
        self.mdp = _make_mdp(config, backend, seed)
        self._high = obs_high(self.mdp)
        self.observation_space = gymnasium.spaces.Box(
            low=np.zeros(len(self._high), dtype=np.float32), high=self._high.astype(np.float32), dtype=np.float32
        )
        self.action_space = gymnasium.spaces.Discrete(n_actions(self.mdp.cfg))
        self.reward_range = reward_range(self.mdp.cfg)

    def _obs(self, raw: np.ndarray) -> np.ndarray:
        return np.minimum(raw, self._high).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            seed = check_seed(seed, "seed")
        super().reset(seed=seed)
        if seed is not None:
            self.mdp.seed = seed
            self.mdp.episode = -1
        episode = None if options is None else options.get("episode")
        return self._obs(self.mdp.reset(episode)), {"episode": self.mdp.episode}

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be 0 (slower), 1 (hold) or 2 (faster), got {action!r}")
        raw, reward, done = self.mdp.step(int(action))  # raises EpisodeOver after the end
        return self._obs(raw), float(reward), False, bool(done), {"speed_factor": self.mdp.speed}


class DmWorkCell(dm_env.Environment):
    """The same MDP as a ``dm_env.Environment`` (discount 1 throughout, the last step included)."""

    def __init__(self, config: TwinConfig | str | Path | None = None, backend: str = "calibrated",
                 seed: int = 0) -> None:
        self.mdp = _make_mdp(config, backend, seed)
        self._high = obs_high(self.mdp)
        self._reset_next = True

    def reset(self) -> dm_env.TimeStep:
        self._reset_next = False
        return dm_env.restart(np.minimum(self.mdp.reset(), self._high))

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next:
            return self.reset()
        raw, reward, done = self.mdp.step(int(action))
        obs = np.minimum(raw, self._high)
        if done:
            self._reset_next = True
            return dm_env.truncation(reward, obs)
        return dm_env.transition(reward, obs)

    def observation_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((len(self._high),), np.float64, np.zeros(len(self._high)), self._high,
                                  name="observation")

    def action_spec(self) -> specs.DiscreteArray:
        return specs.DiscreteArray(n_actions(self.mdp.cfg), name="action")

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")
