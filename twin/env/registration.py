"""The twin's Gymnasium ids, registered once per process, and their dm_env twins.

One id per shipped scenario, from a table (:data:`SCENARIOS`: id -> the config file in
``twin/configs/``), so that a cell shipped later is one line here. Every id takes the
keyword arguments of :class:`twin.env.envs.GymWorkCell` (``backend``, ``seed``,
``episode`` = ``"shift" | "day" | "week"``, ``render_mode`` = ``"rgb_array"``, and
``config`` to override the scenario's file), and :func:`make_dm` builds the same
scenario as a :class:`twin.env.envs.DmWorkCell`::

    gymnasium.make("twin/Realistic-v0", episode="week")
    twin.env.make_dm("twin/Realistic-v0", episode="week")

docs/learning.md lists, per id, the observation, the actions, the seeding, when an
episode is truncated (never terminated) and the ``info`` keys.
"""

from __future__ import annotations

__all__ = ["register_envs", "ENV_IDS", "SCENARIOS", "scenario_config", "make_dm", "make_gym"]

SCENARIOS = {
    "twin/Paper-v0": "paper.toml",
    "twin/Default-v0": "default.toml",
    "twin/Realistic-v0": "realistic.toml",
    "twin/RealisticTargets-v0": "realistic_learner.toml",
    "twin/MachineTending-v0": "machine_tending.toml",
    "twin/TwoShift-v0": "two_shift.toml",
}
"""Gymnasium id -> the scenario's config file in ``twin/configs/``."""

ENTRY_POINT = "twin.env.envs:GymWorkCell"
ENV_IDS = {"twin/WorkCell-v0": ENTRY_POINT, **dict.fromkeys(SCENARIOS, ENTRY_POINT)}
"""Gymnasium id -> entry point (``twin/WorkCell-v0``: the default config, or the ``config`` given)."""


def scenario_config(env_id: str):
    """The config file of scenario ``env_id`` (None for ``twin/WorkCell-v0``: the defaults)."""
    from twin.config import CONFIGS
    from twin.errors import TwinError

    if env_id == "twin/WorkCell-v0":
        return None
    if env_id not in SCENARIOS:
        raise TwinError(f"unknown environment id {env_id!r}; use one of {', '.join(ENV_IDS)}")
    return CONFIGS / SCENARIOS[env_id]


def _kwargs(env_id: str, kwargs: dict) -> dict:
    out = dict(kwargs)
    if out.get("config") is None:
        config = scenario_config(env_id)
        out["config"] = None if config is None else str(config)
    return out


def make_dm(env_id: str, **kwargs):
    """The dm_env twin of Gymnasium id ``env_id``: a :class:`twin.env.envs.DmWorkCell` of the
    same scenario, with the same keyword arguments (``backend``, ``seed``, ``episode``,
    ``config``; no ``render_mode``)."""
    from twin.env.envs import DmWorkCell

    return DmWorkCell(**_kwargs(env_id, kwargs))


def make_gym(env_id: str, **kwargs):
    """The Gymnasium environment of ``env_id`` without Gymnasium's wrappers (a
    :class:`twin.env.envs.GymWorkCell`); ``gymnasium.make(env_id, ...)`` wraps the same."""
    from twin.env.envs import GymWorkCell

    return GymWorkCell(**_kwargs(env_id, kwargs))


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` that is not registered yet."""
    import gymnasium

    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            config = scenario_config(env_id)
            gymnasium.register(id=env_id, entry_point=entry_point,
                               kwargs={} if config is None else {"config": str(config)})
