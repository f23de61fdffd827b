"""The twin's Gymnasium ids, registered once per process."""

from __future__ import annotations

__all__ = ["register_envs", "ENV_IDS"]

ENV_IDS = {"twin/WorkCell-v0": "twin.env.envs:GymWorkCell"}
"""Gymnasium id -> entry point."""


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` that is not registered yet."""
    import gymnasium

    for env_id, entry_point in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point=entry_point)
