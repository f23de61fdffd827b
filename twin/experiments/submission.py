"""A submission to ``twin leaderboard --policy SPEC``: what SPEC names, its digest, and, for an
``obs -> action`` policy, its runs on the held-out stream.

SPEC is one of

* a **policy folder** (a ``twin train`` run or ``policies/<name>``: the twin's DQN, an exported
  library learner, or a tuned controller's ``controller.toml``), or ``module:Class`` (a controller
  class, ``Class(cfg, cycle_times)``, :func:`twin.control.registry.class_controller`): a twin
  controller, run by :func:`twin.experiments.evaluate.seed_job` on the held-out seeds as every
  other row is;
* a **Stable-Baselines3 zip** (``model.zip``, as ``model.save`` writes it: PPO, A2C, DQN or
  sb3-contrib's QR-DQN) with its wrapper (``scaled``: the observation the library learners see,
  :class:`twin.env.wrappers.ScaledObservation`; ``raw``: the environment's own): an ``obs ->
  action`` policy, played greedily (``predict(obs, deterministic=True)``) on
  ``gymnasium.make(env_id, stream="heldout", weeks=..., seed=0)``, episode k being the held-out
  seed k that every controller row runs (:mod:`twin.env.heldout`). Loading a zip unpickles the
  objects it holds (SB3's format): submit only a zip you trust.

:func:`play_heldout` gives each episode's KPIs in :func:`twin.experiments.evaluate.seed_job`'s
form, with the SHA-256 of the speed factors the environment ran, cycle by cycle, so that the
leaderboard's honest-row flag ("identical to ...", one action) compares a submission's decisions
with every other row's exactly as it compares two controllers'.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from array import array
from pathlib import Path

import numpy as np

from twin.errors import TwinError

__all__ = ["WRAPPERS", "is_sb3_zip", "sb3_algo", "SB3Policy", "play_heldout", "spec_digest", "POLICY_FILES"]

WRAPPERS = ("scaled", "raw")
"""A zip's observation wrapper: ``scaled`` (:class:`twin.env.wrappers.ScaledObservation`, what
``twin train --algo sb3-*`` trains on) or ``raw`` (the id's observation as it comes)."""
POLICY_FILES = ("policy.json", "model.safetensors", "controller.toml")
"""The files that make a policy folder's decisions; its digest covers these (all its files if none)."""


def is_sb3_zip(spec: str) -> bool:
    """A spec naming an existing ``.zip`` file (a Stable-Baselines3 model)."""
    return spec.endswith(".zip") and Path(spec).is_file()


def sb3_algo(path: str | Path) -> str:
    """The learner class of an SB3 zip: ``PPO``, ``A2C``, ``DQN`` or ``QRDQN``, from its ``data``
    file's policy class module (and, for actor-critic policies, whether it has PPO's clip range)."""
    try:
        with zipfile.ZipFile(path) as z:
            data = json.loads(z.read("data"))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
        raise TwinError(f"--policy {path}: not a Stable-Baselines3 zip ({' '.join(str(exc).split())[:120]})") \
            from None
    module = str((data.get("policy_class") or {}).get("__module__", ""))
    if module.startswith("sb3_contrib.qrdqn"):
        return "QRDQN"
    if module.startswith("stable_baselines3.dqn"):
        return "DQN"
    if module.startswith("stable_baselines3.common.policies"):
        return "PPO" if "clip_range" in data else "A2C"
    raise TwinError(f"--policy {path}: a Stable-Baselines3 zip of a policy the leaderboard does not load "
                    f"({module or 'no policy class'}); PPO, A2C, DQN and QR-DQN with discrete actions are")


class SB3Policy:
    """A Stable-Baselines3 zip as an ``obs -> action`` policy (greedy). ``algo`` is its learner class."""

    def __init__(self, path: str | Path) -> None:
        from twin.experiments.sb3 import require

        self.path, self.algo = Path(path), sb3_algo(path)
        key = {"PPO": "sb3-ppo", "A2C": "sb3-a2c", "DQN": "sb3-dqn", "QRDQN": "sb3-qrdqn"}[self.algo]
        try:
            self.model = require(key).load(str(self.path), device="cpu")
        except TwinError:
            raise
        except Exception as exc:  # noqa: BLE001  (the user's zip, named in one line)
            raise TwinError(f"--policy {path}: {self.algo}.load fails: {type(exc).__name__}: "
                            f"{' '.join(str(exc).split())[:160]}") from None

    def __call__(self, obs: np.ndarray) -> int:
        action, _ = self.model.predict(obs, deterministic=True)
        return int(np.asarray(action).reshape(-1)[0])


def spec_digest(spec: str) -> str:
    """The first 12 hex digits of the SHA-256 of what ``spec`` runs: a zip's bytes, a policy
    folder's :data:`POLICY_FILES` (names and bytes; all its files if it has none of them), a
    ``module:Class``'s module file; ``"-"`` for a built-in name (static, feedback, ...)."""
    from twin.control.registry import is_class_spec

    h = hashlib.sha256()
    path = Path(spec)
    if path.is_file():
        h.update(path.read_bytes())
    elif path.is_dir():
        files = [path / f for f in POLICY_FILES if (path / f).is_file()] or \
            sorted(p for p in path.iterdir() if p.is_file() and not p.name.startswith("."))
        for f in files:
            h.update(f.name.encode() + b"\0" + f.read_bytes())
    elif is_class_spec(spec):
        import importlib

        module = importlib.import_module(spec.partition(":")[0])
        origin = getattr(module, "__file__", None)
        if not origin:
            return "-"
        h.update(Path(origin).read_bytes())
    else:
        return "-"
    return h.hexdigest()[:12]


def play_heldout(env_id: str, policy, seeds: int, weeks: int, wrapper: str = "scaled", config: str | None = None,
                 first_seed: int = 0) -> list[dict]:
    """Play ``policy`` (obs -> action) on ``seeds`` held-out episodes of ``env_id`` (the stream of
    :func:`twin.env.heldout.evaluate_policy`: episode k is ``twin evaluate``'s seed ``first_seed + k``).

    Returns one dict per seed with :data:`twin.env.mdp.KPI_KEYS` and ``"decisions"``:
    ``{"sf_digest", "actions", "action_names"}``, the SHA-256 of the speed factors of every cycle
    (:class:`twin.experiments.evaluate._Decisions`' digest) and the action counts."""
    import gymnasium

    import twin.env  # noqa: F401  (registers the ids)
    from twin.env.mdp import KPI_KEYS
    from twin.env.wrappers import ScaledObservation
    from twin.errors import check_count, check_seed

    if wrapper not in WRAPPERS:
        raise TwinError(f"--wrapper must be one of {', '.join(WRAPPERS)}, got {wrapper!r}")
    seeds, weeks = check_count(seeds, "seeds"), check_count(weeks, "weeks")
    first_seed = check_seed(first_seed, "first_seed")
    kwargs = {} if config is None else {"config": config}
    env = gymnasium.make(env_id, stream="heldout", weeks=weeks, seed=first_seed, **kwargs)
    if wrapper == "scaled":
        env = ScaledObservation(env)
    mdp = env.unwrapped.mdp
    names = list(mdp.actions.names)
    runs = []
    try:
        for k in range(seeds):
            obs, _ = env.reset(options={"episode": k})
            if callable(getattr(policy, "reset", None)):
                policy.reset()
            sfs, counts = [], [0] * len(names)
            step_speed = mdp.step_speed

            def recorded(sf, _step=step_speed, _sfs=sfs):
                _sfs.append(sf)
                return _step(sf)

            mdp.step_speed = recorded  # shadows the method for this episode; removed below
            try:
                done = False
                while not done:
                    action = policy(obs)
                    if isinstance(action, bool) or not isinstance(action, (int, np.integer)) \
                            or not 0 <= int(action) < len(names):
                        raise TwinError(f"the submitted policy returned the action {action!r}; {env_id} takes "
                                        f"{mdp.actions.describe()}")
                    counts[int(action)] += 1
                    obs, _, _, done, info = env.step(int(action))
            finally:
                del mdp.step_speed
            run = {key: info[f"kpi_{key}"] for key in KPI_KEYS}
            run["decisions"] = {"sf_digest": hashlib.sha256(array("d", sfs).tobytes()).hexdigest(),
                                "actions": counts, "action_names": names}
            runs.append(run)
    finally:
        env.close()
    return runs
