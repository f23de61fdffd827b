"""``twin train``: the paper's DQN on the twin, top to bottom.

Seeding, environment, networks, the loop, logging, as in CleanRL's ``dqn.py``.
One training episode is one simulated day; after every transition one
gradient step is taken on a random minibatch (the paper's regime).

The run directory gets ``config.toml`` (fully resolved), ``run.json`` (seed,
backend, versions), ``metrics.csv`` (one row per episode), ``checkpoint.pt``
(every ``dqn.checkpoint_every`` episodes and at the end, written atomically),
``policy.pt`` (the trained greedy policy) and ``training.png`` (Fig. 6 panels).

``--resume`` continues from the last checkpoint. Everything a run depends on is
in it (networks, optimiser, replay, normaliser, the exploration generator's
state, the metrics so far) and every episode's line randomness comes from
(seed, episode), so a resumed run ends with the same ``metrics.csv`` (the
``wall_s`` column aside, which is wall-clock time) and the same weights as one
that was never interrupted.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from twin.config import TwinConfig, config_to_toml
from twin.errors import TwinError
from twin.robot.backends import make_backend
from twin.rl.agent import DQNAgent
from twin.rl.checkpoint import CHECKPOINT_FILE, CHECKPOINT_KIND, POLICY_FILE, POLICY_KIND, load_checked, save_atomic
from twin.rl.mdp import N_ACTIONS, OBS_NAMES, WorkCellMDP
from twin.rl.normalize import MinMaxNormalizer
from twin.rl.plots import training_curves
from twin.rl.replay import ReplayBuffer

__all__ = ["train", "METRICS_HEADER", "TrainResult", "episode_epsilon"]

METRICS_HEADER = ("episode", "score", "products", "robot_idle_s", "human_idle_s", "epsilon", "loss", "wall_s")


@dataclass
class TrainResult:
    rows: list[dict]
    out: Path
    steps: int
    wall_s: float


def episode_epsilon(cfg: TwinConfig, episode: int) -> float:
    """Exploration rate of ``episode``: epsilon_start x decay^episode, floored."""
    d = cfg.dqn
    return max(d.epsilon_min, d.epsilon_start * d.epsilon_decay**episode)


def _write_metrics(path: Path, rows: list[dict]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(METRICS_HEADER)
    for r in rows:
        w.writerow([r["episode"], repr(r["score"]), r["products"], repr(r["robot_idle_s"]),
                    repr(r["human_idle_s"]), repr(r["epsilon"]), repr(r["loss"]), f"{r['wall_s']:.3f}"])
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(buf.getvalue())
    os.replace(tmp, path)


def policy_payload(agent: DQNAgent, norm: MinMaxNormalizer, cfg: TwinConfig) -> dict:
    return {
        "kind": POLICY_KIND,
        "obs_names": list(OBS_NAMES),
        "hidden": list(cfg.dqn.hidden),
        "n_actions": N_ACTIONS,
        "state_dict": agent.online.state_dict(),
        "norm_low": torch.from_numpy(norm.low.copy()),
        "norm_high": torch.from_numpy(norm.high.copy()),
        "speed_step": cfg.rl.speed_step,
        "config_toml": config_to_toml(cfg),
    }


def train(cfg: TwinConfig, out: Path, backend_name: str = "calibrated", seed: int = 0,
          resume: bool = False, episodes: int | None = None, progress: bool = True,
          stop_after: int | None = None) -> TrainResult:
    """Train a DQN for ``episodes`` (default ``cfg.dqn.episodes``) into run directory ``out``.

    ``stop_after`` ends the process's work after that many episodes of this call
    (to test resumption); the run directory is then as a crash would leave it.
    """
    episodes = episodes or cfg.dqn.episodes
    out.mkdir(parents=True, exist_ok=True)
    ckpt_path = out / CHECKPOINT_FILE

    # -- seeding ------------------------------------------------------------------
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)

    # -- environment --------------------------------------------------------------
    backend = make_backend(backend_name, cfg)
    mdp = WorkCellMDP(cfg, backend, seed)

    # -- networks, memory, normaliser -------------------------------------------------
    agent = DQNAgent(cfg.dqn, len(OBS_NAMES), N_ACTIONS)
    replay = ReplayBuffer(cfg.dqn.replay_size, len(OBS_NAMES))
    norm = MinMaxNormalizer(len(OBS_NAMES))
    rows: list[dict] = []
    start = 0

    if resume:
        if not ckpt_path.is_file():
            raise TwinError(f"nothing to resume in {out}: no {CHECKPOINT_FILE}; start without --resume")
        ck = load_checked(ckpt_path, CHECKPOINT_KIND, "checkpoint")
        if ck["config_toml"] != config_to_toml(cfg) or ck["seed"] != seed or ck["backend"] != backend_name:
            raise TwinError(f"checkpoint {ckpt_path} was made with another config, seed or backend; "
                            "resume with the same --config, --seed and --backend")
        agent.load(ck["agent"])
        replay.load({k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in ck["replay"].items()})
        norm.load({k: v.numpy() for k, v in ck["norm"].items()})
        rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        rows = [dict(r) for r in ck["metrics"]]
        start = int(ck["episode"])
    else:
        (out / "config.toml").write_text(config_to_toml(cfg))
        (out / "run.json").write_text(json.dumps({
            "seed": seed, "backend": backend_name, "episodes": episodes,
            "python": platform.python_version(), "torch": torch.__version__,
            "numpy": np.__version__, "mujoco": __import__("mujoco").__version__,
            "machine": platform.machine(),
        }, indent=2))
    _write_metrics(out / "metrics.csv", rows)

    def checkpoint(next_episode: int) -> None:
        save_atomic({
            "kind": CHECKPOINT_KIND, "episode": next_episode, "seed": seed, "backend": backend_name,
            "config_toml": config_to_toml(cfg),
            "agent": agent.state(),
            "replay": {k: (torch.from_numpy(v) if isinstance(v, np.ndarray) else v)
                       for k, v in replay.state().items()},
            "norm": {k: torch.from_numpy(v) for k, v in norm.state().items()},
            "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "metrics": rows,
        }, ckpt_path)

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, initial=start, unit="ep", dynamic_ncols=True)

    # -- the loop -----------------------------------------------------------------
    batch = cfg.dqn.batch_size
    t_run, steps = time.perf_counter(), 0
    for episode in range(start, episodes):
        t_ep = time.perf_counter()
        epsilon = episode_epsilon(cfg, episode)
        obs = mdp.reset(episode)
        norm.update(obs)
        score, loss_sum, n_loss = 0.0, 0.0, 0
        done = False
        while not done:
            if rng.random() < epsilon:
                action = int(rng.integers(N_ACTIONS))
            else:
                action = agent.greedy(norm(obs))
            next_obs, reward, done = mdp.step(action)
            norm.update(next_obs)
            replay.add(obs, action, reward, next_obs)
            if len(replay) >= batch:
                idx = replay.sample(rng, batch)
                loss_sum += agent.train_step(norm(replay.obs[idx]), replay.actions[idx],
                                             replay.rewards[idx], norm(replay.next_obs[idx]))
                n_loss += 1
            obs = next_obs
            score += reward
            steps += 1

        # -- logging ----------------------------------------------------------------
        shifts = mdp.line.shifts.values()
        row = {
            "episode": episode, "score": score, "products": mdp.line.counters.finished,
            "robot_idle_s": sum(s.robot_idle_s for s in shifts),
            "human_idle_s": sum(s.human_idle_s for s in shifts),
            "epsilon": epsilon, "loss": loss_sum / max(n_loss, 1), "wall_s": time.perf_counter() - t_ep,
        }
        rows.append(row)
        _write_metrics(out / "metrics.csv", rows)
        if bar is not None:
            bar.set_postfix(score=f"{score:.0f}", idle=f"{row['robot_idle_s'] + row['human_idle_s']:.0f}s",
                            products=row["products"])
            bar.update(1)
        last = episode + 1 == episodes
        if (episode + 1) % cfg.dqn.checkpoint_every == 0 or last:
            checkpoint(episode + 1)
        if stop_after is not None and episode + 1 - start >= stop_after and not last:
            break
    else:
        save_atomic(policy_payload(agent, norm, cfg), out / POLICY_FILE)
        training_curves(rows, out / "training.png", title=f"DQN {list(cfg.dqn.hidden)}, {cfg.rl.reward} reward")
    if bar is not None:
        bar.close()
    return TrainResult(rows, out, steps, time.perf_counter() - t_run)

