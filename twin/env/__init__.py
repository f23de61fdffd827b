"""The line as a decision process: the paper's MDP (``mdp``) and its standard environments (``envs``:
``DmWorkCell`` for dm_env, ``GymWorkCell`` for Gymnasium). Importing this package registers the
Gymnasium ids (``twin/WorkCell-v0``); ``gymnasium.make("twin.env:twin/WorkCell-v0")`` imports it first."""

from twin.env.registration import register_envs

__all__ = ["register_envs"]

register_envs()
