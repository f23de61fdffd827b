"""``twin bench --rl``: training and environment speed, against a baseline in the same run.

* ``env_decisions_per_s``: the calibrated MDP stepped with random actions, no learner;
* ``twin_train_steps_per_s``: ``twin train``'s loop (env step, epsilon-greedy act,
  replay, one gradient step per decision) on the twin;
* ``ours_cartpole_steps_per_s`` / ``sb3_cartpole_steps_per_s``: the same agent and
  Stable-Baselines3's DQN on CartPole-v1 with one gradient step per env step, the
  same network (64, 64) and batch (32); ``sb3_on_twin_steps_per_s``: SB3's DQN
  training on ``twin/Default-v1`` as it is. SB3 is an optional extra:
  ``pip install -e '.[bench]'``.
"""

from __future__ import annotations

import dataclasses
import tempfile
import time
from pathlib import Path

import numpy as np

from twin.config import load_config

__all__ = ["run_rl_bench"]


def _env_rate(steps: int) -> float:
    from twin.robot.backends import CalibratedBackend
    from twin.env.mdp import WorkCellMDP

    cfg = load_config()
    mdp = WorkCellMDP(cfg, CalibratedBackend(cfg), seed=0)
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 3, steps)
    mdp.reset(0)
    t0 = time.perf_counter()
    for a in actions:
        if mdp.step(int(a))[2]:
            mdp.reset()
    return steps / (time.perf_counter() - t0)


def _ours_cartpole(steps: int) -> float:
    import gymnasium
    import torch

    from twin.dqn.agent import DQNAgent
    from twin.dqn.replay import ReplayBuffer

    torch.set_num_threads(1)
    cfg = dataclasses.replace(load_config().dqn, hidden=(64, 64), lr=1e-3, gamma=0.99)
    env = gymnasium.make("CartPole-v1")
    agent = DQNAgent(cfg, 4, 2)
    replay = ReplayBuffer(steps, 4)
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    obs = obs.astype(np.float64)
    t0 = time.perf_counter()
    for _ in range(steps):
        a = int(rng.integers(2)) if rng.random() < 0.1 else agent.greedy(obs)
        nxt, r, term, trunc, _ = env.step(a)
        nxt = nxt.astype(np.float64)
        replay.add(obs, a, float(r), nxt)
        if len(replay) >= 32:
            idx = replay.sample(rng, 32)
            agent.train_step(replay.obs[idx], replay.actions[idx], replay.rewards[idx], replay.next_obs[idx])
        obs = nxt
        if term or trunc:
            obs, _ = env.reset()
            obs = obs.astype(np.float64)
    return steps / (time.perf_counter() - t0)


def _sb3_cartpole(steps: int, env_id: str = "CartPole-v1") -> float | None:
    try:
        from stable_baselines3 import DQN
    except ImportError:
        return None
    import gymnasium
    import torch

    import twin.env  # noqa: F401  (registers twin/Default-v1)

    torch.set_num_threads(1)
    model = DQN("MlpPolicy", gymnasium.make(env_id), learning_starts=32, batch_size=32, train_freq=1, gradient_steps=1,
                target_update_interval=500, policy_kwargs={"net_arch": [64, 64]}, seed=0, verbose=0,
                device="cpu")
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps)
    return steps / (time.perf_counter() - t0)


def run_rl_bench(steps: int = 20000, train_episodes: int = 6) -> dict:
    from twin.experiments.train import train

    env_rate = _env_rate(steps)
    with tempfile.TemporaryDirectory() as tmp:
        result = train(load_config(), Path(tmp) / "run", episodes=train_episodes, progress=False)
    ours = _ours_cartpole(steps)
    sb3 = _sb3_cartpole(steps)
    sb3_twin = _sb3_cartpole(steps, "twin/Default-v1")
    return {
        "env_decisions_per_s": env_rate,
        "twin_train_steps_per_s": result.steps / result.wall_s,
        "twin_500_episode_estimate_s": 500 * result.wall_s / train_episodes,
        "ours_cartpole_steps_per_s": ours,
        "sb3_cartpole_steps_per_s": sb3,
        "ours_over_sb3": ours / sb3 if sb3 else None,
        "sb3_on_twin_steps_per_s": sb3_twin,
    }
