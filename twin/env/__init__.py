"""The line as a decision process: the paper's MDP (``mdp``) and its standard environments (``envs``:
``DmWorkCell`` for dm_env, ``GymWorkCell`` for Gymnasium, registered as ``twin/WorkCell-v0``)."""
