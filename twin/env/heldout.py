"""An ``obs -> action`` policy on the held-out stream, scored as ``twin evaluate --seeds`` scores a controller.

:func:`evaluate_policy` plays a policy on ``gymnasium.make(env_id, stream="heldout")``, one
episode per held-out seed (episode k is ``twin evaluate``'s run of seed ``first_seed + k``,
:data:`twin.env.mdp.STREAMS`), and reports each episode's KPIs (:data:`twin.env.mdp.KPI_KEYS`)
with their mean and Student-t 95% interval, as :func:`twin.experiments.evaluate.evaluate_seeds`
does (the same runs, so the same figures, to the bit, for a policy that decides as a controller
does)::

    from twin.env.heldout import evaluate_policy
    result = evaluate_policy("twin/RealisticTargets-v2", lambda obs: 1, seeds=5, weeks=3)
    result["metrics"]["cost_per_good_product"]   # {"mean", "ci95", "values"}: feedback-tuned's
"""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["evaluate_policy"]


def evaluate_policy(env_id: str, policy: Callable[[np.ndarray], int], seeds: int = 5, weeks: int = 3,
                    first_seed: int = 0, scaled: bool = False, **kwargs: object) -> dict:
    """Play ``policy`` (observation -> action; its ``reset()``, if it has one, is called before each
    episode) on ``seeds`` held-out episodes of ``weeks`` weeks of ``env_id``.

    Args:
        env_id: a twin Gymnasium id (``"twin/Realistic-v1"``, ...).
        policy: called with each observation (float32, raw, or scaled with ``scaled``), returns
            the action.
        seeds: how many held-out seeds, from ``first_seed`` on (``twin evaluate``'s ``--seeds`` and
            ``--seed``).
        weeks: the weeks of each episode (``--weeks``).
        scaled: wrap the environment in :class:`twin.env.wrappers.ScaledObservation` (the input
            of the library learners' policies).
        **kwargs: further keyword arguments of the id (``backend``, ``config``).

    Returns:
        ``{"env_id", "seeds": [s, ...], "weeks", "metrics": {KPI: {"mean", "ci95", "values"}},
        "actions": [count per action]}``; a KPI that is None on some seed (no good product) has
        mean and ci95 None.
    """
    import gymnasium

    import twin.env  # noqa: F401  (registers the ids)
    from twin.env.mdp import KPI_KEYS
    from twin.env.wrappers import ScaledObservation
    from twin.errors import check_count, check_seed
    from twin.stats import mean_ci95

    seeds = check_count(seeds, "seeds")
    first_seed = check_seed(first_seed, "first_seed")
    check_seed(first_seed + seeds - 1, "first_seed + seeds - 1")
    env = gymnasium.make(env_id, stream="heldout", weeks=weeks, seed=first_seed, **kwargs)
    if scaled:
        env = ScaledObservation(env)
    counts = [0] * int(env.action_space.n)
    per_seed = []
    for k in range(seeds):
        obs, _ = env.reset(options={"episode": k})
        if callable(getattr(policy, "reset", None)):
            policy.reset()
        done = False
        while not done:
            action = policy(obs)
            counts[int(action)] += 1
            obs, _, _, done, info = env.step(action)
        per_seed.append({key: info[f"kpi_{key}"] for key in KPI_KEYS})
    env.close()
    metrics = {}
    for key in KPI_KEYS:
        values = [r[key] for r in per_seed]
        metrics[key] = mean_ci95(values) if all(v is not None for v in values) else \
            {"mean": None, "ci95": None, "values": values}
    return {"env_id": env_id, "seeds": list(range(first_seed, first_seed + seeds)), "weeks": weeks,
            "metrics": metrics, "actions": counts}
