"""Environments that feed one learner: in this process, or one per Ray actor.

``twin train --envs N`` collects from ``N`` copies of the work-cell MDP. Each
copy plays whole episodes; episode ``e`` is a function of (seed, e) alone
(:meth:`twin.env.mdp.WorkCellMDP.reset`), so it is the same episode whichever
copy plays it, and a run with ``N`` copies sees the very episodes that a run
with one copy sees. With ``N > 1`` the copies are Ray actors
(:mod:`twin.parallel`), each with its own backend: with the physics backend,
its own MuJoCo cell on its own core, so ``N`` cycles are simulated at once.

Both kinds answer the same three calls, addressed by copy index ``k``:
``reset(k, episode) -> obs (n_obs,)``, ``step({k: action}) -> {k: (obs, reward,
done)}`` (all the given copies step concurrently) and ``summary(k) -> dict``
(products and idle [s] of the episode just played).
"""

from __future__ import annotations

import numpy as np

from twin.config import TwinConfig, config_from_dict, config_to_dict

__all__ = ["LocalEnvs", "RayEnvs", "make_envs"]


class _Copy:
    """One MDP with its own backend, as a Ray actor holds it."""

    def __init__(self, data: dict, backend_name: str, seed: int) -> None:
        from twin.env.mdp import WorkCellMDP
        from twin.robot.backends import make_backend

        cfg = config_from_dict(data, "<env worker>")
        self.mdp = WorkCellMDP(cfg, make_backend(backend_name, cfg), seed)

    def reset(self, episode: int) -> np.ndarray:
        return self.mdp.reset(episode)

    def step(self, action: int) -> tuple[np.ndarray, float, bool]:
        return self.mdp.step(action)

    def summary(self) -> dict:
        line = self.mdp.line
        shifts = line.shifts.values()
        return {"products": line.counters.finished,
                "robot_idle_s": sum(s.robot_idle_s for s in shifts),
                "human_idle_s": sum(s.human_idle_s for s in shifts),
                "energy_kwh": sum(s.energy_j for s in shifts) / 3.6e6,
                "defects": sum(s.scrapped for s in shifts)}


class LocalEnvs:
    """``n`` MDP copies in this process, stepped one after another."""

    def __init__(self, cfg: TwinConfig, backend_name: str, seed: int, n: int = 1) -> None:
        data = config_to_dict(cfg)
        self.copies = [_Copy(data, backend_name, seed) for _ in range(n)]

    def __len__(self) -> int:
        return len(self.copies)

    def reset(self, k: int, episode: int) -> np.ndarray:
        return self.copies[k].reset(episode)

    def step(self, actions: dict[int, int]) -> dict[int, tuple[np.ndarray, float, bool]]:
        return {k: self.copies[k].step(a) for k, a in actions.items()}

    def summary(self, k: int) -> dict:
        return self.copies[k].summary()

    def close(self) -> None:
        self.copies.clear()


class RayEnvs:
    """``n`` MDP copies, one per Ray actor (one CPU each, or a share of them), stepped concurrently."""

    def __init__(self, cfg: TwinConfig, backend_name: str, seed: int, n: int) -> None:
        from twin.parallel import actor_class, get

        self._get = get
        data = config_to_dict(cfg)
        remote = actor_class(_Copy, n)
        self.actors = [remote.remote(data, backend_name, seed) for _ in range(n)]

    def __len__(self) -> int:
        return len(self.actors)

    def reset(self, k: int, episode: int) -> np.ndarray:
        return self._get(self.actors[k].reset.remote(episode))

    def step(self, actions: dict[int, int]) -> dict[int, tuple[np.ndarray, float, bool]]:
        refs = {k: self.actors[k].step.remote(a) for k, a in actions.items()}
        return {k: self._get(ref) for k, ref in refs.items()}

    def summary(self, k: int) -> dict:
        return self._get(self.actors[k].summary.remote())

    def close(self) -> None:
        from twin.parallel import kill

        for actor in self.actors:
            kill(actor)
        self.actors.clear()


def make_envs(cfg: TwinConfig, backend_name: str, seed: int, n: int = 1) -> LocalEnvs | RayEnvs:
    """One copy in this process, or ``n > 1`` copies on Ray."""
    return LocalEnvs(cfg, backend_name, seed) if n == 1 else RayEnvs(cfg, backend_name, seed, n)
