"""The line as a decision process: the paper's MDP (``mdp``) and its standard environments (``envs``:
``DmWorkCell`` for dm_env, ``GymWorkCell`` for Gymnasium). Importing this package registers the
Gymnasium ids (``twin/WorkCell-v0`` and one per shipped scenario, :data:`SCENARIOS`); ``gymnasium.make("twin.env:twin/WorkCell-v0")`` imports it first."""

from twin.env.registration import ENV_IDS, SCENARIOS, make_dm, make_gym, register_envs

__all__ = ["register_envs", "make_dm", "make_gym", "ENV_IDS", "SCENARIOS"]

register_envs()
