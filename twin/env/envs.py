"""Standard interfaces to the MDP: a ``dm_env.Environment`` and a ``gymnasium.Env``.

``import twin.env`` registers the Gymnasium one once per shipped scenario (``twin/Paper-v0``,
``twin/Default-v1``, ``twin/Realistic-v1``, ...; :mod:`twin.env.registration`), and
:func:`twin.env.registration.make_dm` gives the dm_env twin of each id::

    env = gymnasium.make("twin/Realistic-v1", backend="calibrated", episode="shift",
                         render_mode="rgb_array")

``step``'s ``info`` is the step's outcome (:data:`twin.env.mdp.INFO_KEYS`) with ``episode_index``
(not ``episode``, which Gymnasium's and SB3's episode statistics own), the step's safety cost
``cost`` and, on an episode's last step, its KPIs (``kpi_*``); ``render()`` with
``render_mode="rgb_array"`` is a frame of the cell (:meth:`GymWorkCell.render`). An unseeded
first ``reset()`` draws fresh entropy, as Gymnasium's convention is; ``stream="heldout"``
plays ``twin evaluate``'s held-out runs.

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
from twin.env.mdp import OBS_HIGH as OBS_BOUNDS
from twin.env.mdp import OBS_NAMES, WorkCellMDP, n_actions, reward_range, safety_cost
from twin.errors import TwinError, check_seed

__all__ = ["GymWorkCell", "DmWorkCell", "OBS_HIGH", "CellFrames", "RENDER_SIZE", "decision_bound"]

OBS_HIGH = np.array([OBS_BOUNDS[n] for n in OBS_NAMES])
"""Upper bounds (10,) of the paper's observation: times [s], SF, products, fractions, indices."""
NEXT_BREAK_HIGH = OBS_BOUNDS["next_break_s"]
"""Upper bound of ``next_break_s`` [s] (a run of 260 working days is 2.2e7 s; beyond a
break-free run's first 116 days the value is clipped)."""


def obs_high(mdp: WorkCellMDP) -> np.ndarray:
    """The observation space's upper bounds for the MDP's layout (:data:`twin.env.mdp.OBS_HIGH`); the
    weekday's and the shift's are the calendar's own (the last working weekday, the last shift)."""
    from twin.human.calendar import Calendar

    cal = Calendar(mdp.cfg.line)
    own = {"weekday": float(max(cal.working_days)), "shift": float(cal.shifts_per_day - 1)}
    return np.array([own.get(n, OBS_BOUNDS[n]) for n in mdp.names])


RENDER_SIZE = (480, 360)
"""Width and height [px] of :meth:`GymWorkCell.render`'s frames."""
RENDER_CAMERA = "overview"


def _make_mdp(config: TwinConfig | str | Path | None, backend: str, seed: int,
              episode: str | None = None, stream: str = "train", weeks: int | None = None) -> WorkCellMDP:
    from twin.robot.backends import BACKENDS

    if backend not in BACKENDS:
        raise TwinError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}")
    cfg = config if isinstance(config, TwinConfig) else load_config(config)
    return WorkCellMDP(cfg, make_backend(backend, cfg), check_seed(seed, "seed"), episode, stream, weeks)


def decision_bound(mdp: WorkCellMDP, days: int | None = None) -> int:
    """An upper bound on the decisions of an episode of ``days`` working days (default the
    MDP's own): ``ceil(line time / (fastest cycle x rl.action_repeat)) + 1``, the fastest
    cycle being the shortest pre-place motion [s] of any row of the robot's swept table
    (:func:`twin.robot.backends.cycle_table`) at any swept SF, faster than any SF the robot
    may run; a cycle's place, waits, blocking and safety slowdowns only lengthen it."""
    import math

    from twin.human.calendar import Calendar
    from twin.robot.backends import cycle_table

    table = getattr(mdp.backend, "table", None) or cycle_table(mdp.cfg)
    fastest = float(np.min(table.pre_s))
    days = mdp.cfg.rl.episode_days if days is None else days
    horizon = mdp._horizon_s if mdp._horizon_s is not None and days == mdp.cfg.rl.episode_days \
        else days * Calendar(mdp.cfg.line).day_s
    return math.ceil(horizon / (fastest * mdp.cfg.rl.action_repeat)) + 1


class CellFrames:
    """Frames of the cell for an MDP (``render_mode="rgb_array"``), through
    :class:`twin.render.renderer.OffscreenRenderer` from the ``overview`` camera.

    On the physics backend the frame is the MuJoCo cell as the line left it (the arm
    where its last cycle ended, the products where they lie). On the calibrated backend,
    which has no MuJoCo state, it is a physics cell of the config's built once and posed
    at home, with one product on each buffer slot the line has filled (their housings on
    the slots' sites, caps seated), and the operator at rest: the buffer's fill, not
    the arm's motion."""

    def __init__(self, mdp: WorkCellMDP) -> None:
        self.mdp = mdp
        self._renderer = None
        self._cell = None

    def frame(self) -> np.ndarray:
        import mujoco

        from twin.render.renderer import VIDEO, OffscreenRenderer

        backend = self.mdp.backend
        own = getattr(backend, "cell", None)
        if own is not None:
            cell, data = own, own.data
        else:
            if self._cell is None:
                from twin.robot.backends import PhysicsBackend

                self._cell = PhysicsBackend(self.mdp.cfg, table=backend.table).cell
            cell = self._cell
            cell.reset()
            data = cell.data
            line = self.mdp.line
            slots = [slot for _, slot, _ in line.buffer] if line is not None else []
            station = cell.human_qpos()
            for index, slot in enumerate(slots):
                from twin.cell import names

                site = data.site(names.buffer_slot_site(slot)).xpos
                qpos = station.copy()
                qpos[0:3] = site
                qpos[7:10] = site + (station[7:10] - station[0:3])
                cell.set_product_qpos(index, qpos)
            mujoco.mj_forward(cell.model, data)
        if self._renderer is None:
            width, height = RENDER_SIZE
            self._renderer = OffscreenRenderer(cell.model, width, height, VIDEO,
                                               safety_mode=None if self.mdp.cfg.safety.mode == "off"
                                               else self.mdp.cfg.safety.mode)
        return self._renderer.render(data, RENDER_CAMERA)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __getstate__(self) -> dict:  # the GL context and the cell are rebuilt where needed
        return {"mdp": self.mdp, "_renderer": None, "_cell": None}


class GymWorkCell(gymnasium.Env):
    """The robot cell's MDP as a Gymnasium environment.

    Args:
        config: a TwinConfig, the path of a TOML config, or None for the defaults.
        backend: "calibrated" (fast) or "physics" (MuJoCo every cycle).
        seed: the run's seed; None (the default): the first ``reset()`` without a seed draws
            one from fresh entropy (Gymnasium's convention, so that copies in a vector env
            differ), ``"heldout"``: 0, the first held-out seed.
        episode: "shift", "day" or "week" (:data:`twin.env.mdp.EPISODE_LENGTHS`); None:
            the config's ``rl.episode_days`` working days.
        stream: "train" (training days) or "heldout" (``twin evaluate``'s runs; episode k
            is held-out seed ``seed + k``; :data:`twin.env.mdp.STREAMS`).
        weeks: a held-out episode's weeks (default 3, ``twin evaluate``'s).
        render_mode: None or "rgb_array" (:meth:`render`).

    ``step``'s ``info`` holds :data:`twin.env.mdp.INFO_KEYS`, ``episode_index``, ``cost`` (the
    step's safety cost, :func:`twin.env.mdp.safety_cost`) and, on an episode's last step
    only, ``kpi_<name>`` for each of :data:`twin.env.mdp.KPI_KEYS` (the episode's cost per
    good product, OEE, good products, ...).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, config: TwinConfig | str | Path | None = None, backend: str = "calibrated",
                 seed: int | None = None, episode: str | None = None, render_mode: str | None = None,
                 stream: str = "train", weeks: int | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise TwinError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self._seed_given = seed is not None or stream == "heldout"
        self.mdp = _make_mdp(config, backend, 0 if seed is None else seed, episode, stream, weeks)
        self.max_decisions = decision_bound(self.mdp)
        """An upper bound on an episode's decisions (:func:`decision_bound`)."""
        self._limit_checked = False
        self._frames = CellFrames(self.mdp) if render_mode == "rgb_array" else None
        self._high = obs_high(self.mdp)
        self.observation_space = gymnasium.spaces.Box(
            low=np.zeros(len(self._high), dtype=np.float32), high=self._high.astype(np.float32), dtype=np.float32
        )
        self.action_space = gymnasium.spaces.Discrete(n_actions(self.mdp.cfg))
        self.reward_range = reward_range(self.mdp.cfg)

    def _obs(self, raw: np.ndarray) -> np.ndarray:
        return np.minimum(raw, self._high).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: with ``seed``, episode 0 of that seed; without, the next episode
        (the first unseeded reset of an environment made without a seed draws the run's seed
        from ``self.np_random``, fresh entropy); ``options={"episode": k}``: episode k."""
        if seed is not None:
            seed = check_seed(seed, "seed")
        super().reset(seed=seed)
        if seed is not None:
            self.mdp.seed = seed
            self.mdp.episode = -1
            self._seed_given = True
        elif not self._seed_given:  # Gymnasium's convention: fresh entropy, through self.np_random
            self.mdp.seed = int(self.np_random.integers(0, 2**32 - 1, dtype=np.int64))
            self.mdp.episode = -1
            self._seed_given = True
        self._check_limit()
        episode = None if options is None else options.get("episode")
        obs = self._obs(self.mdp.reset(episode))
        info = self.mdp.step_info()
        return obs, {"episode_index": self.mdp.episode, **info, "cost": 0.0}

    def _check_limit(self) -> None:
        """Warn once if Gymnasium's ``TimeLimit`` (the id's registered ``max_episode_steps``) could
        end an episode of this environment (a ``config=`` with more decisions than its id's) before
        the line does."""
        if self._limit_checked:
            return
        self._limit_checked = True
        registered = None if self.spec is None else gymnasium.registry.get(self.spec.id)  # make()'s copy has None
        limit = None if registered is None else registered.max_episode_steps
        if limit is not None and limit < self.max_decisions:
            import warnings

            warnings.warn(f"{self.spec.id}'s max_episode_steps ({limit}) is below this configuration's bound on an "
                          f"episode's decisions ({self.max_decisions}), so Gymnasium's TimeLimit may cut an episode "
                          f"short; make it with max_episode_steps={self.max_decisions}", stacklevel=3)

    def step(self, action):
        if not self.action_space.contains(action):
            raise ValueError(f"action must be {self.mdp.actions.describe()}, got {action!r}")
        raw, reward, done = self.mdp.step(int(action))  # raises EpisodeOver after the end
        info = self.mdp.step_info()
        info = {"episode_index": self.mdp.episode, **info, "cost": safety_cost(info, self.mdp.cfg)}
        if done:
            info.update({f"kpi_{k}": v for k, v in self.mdp.episode_kpis().items()})
        return self._obs(raw), float(reward), False, bool(done), info

    def render(self):
        """With ``render_mode="rgb_array"``: an (H, W, 3) uint8 frame of the cell
        (:class:`CellFrames` says what it shows on each backend); else None."""
        if self._frames is None:
            return None
        return self._frames.frame()

    def close(self) -> None:
        if self._frames is not None:
            self._frames.close()
        super().close()


class DmWorkCell(dm_env.Environment):
    """The same MDP as a ``dm_env.Environment`` (discount 1 throughout, the last step included);
    :attr:`info` is the last step's outcome, as Gymnasium's ``info``. ``stream`` and ``weeks`` as
    :class:`GymWorkCell`'s (``"heldout"``: episode k is held-out seed ``seed + k``)."""

    def __init__(self, config: TwinConfig | str | Path | None = None, backend: str = "calibrated",
                 seed: int = 0, episode: str | None = None, stream: str = "train", weeks: int | None = None) -> None:
        self.mdp = _make_mdp(config, backend, seed, episode, stream, weeks)
        self._high = obs_high(self.mdp)
        self._reset_next = True

    def reset(self) -> dm_env.TimeStep:
        self._reset_next = False
        return dm_env.restart(np.minimum(self.mdp.reset(), self._high))

    def step(self, action) -> dm_env.TimeStep:
        if self._reset_next:
            return self.reset()
        if isinstance(action, (bool, np.bool_)) or not 0 <= int(action) < self.mdp.actions.n:
            raise ValueError(f"action must be {self.mdp.actions.describe()}, got {action!r}")
        raw, reward, done = self.mdp.step(int(action))
        obs = np.minimum(raw, self._high)
        if done:
            self._reset_next = True
            return dm_env.truncation(reward, obs)
        return dm_env.transition(reward, obs)

    @property
    def info(self) -> dict:
        """The last step's outcome (:data:`twin.env.mdp.INFO_KEYS`)."""
        return self.mdp.step_info()

    def observation_spec(self) -> specs.BoundedArray:
        return specs.BoundedArray((len(self._high),), np.float64, np.zeros(len(self._high)), self._high,
                                  name="observation")

    def action_spec(self) -> specs.DiscreteArray:
        return specs.DiscreteArray(n_actions(self.mdp.cfg), name="action")

    def reward_spec(self) -> specs.Array:
        return specs.Array((), np.float64, name="reward")
