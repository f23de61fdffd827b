"""The paper's studies, run in parallel on Ray (:func:`twin.parallel.map_jobs`).

* ``gamma_reward`` (Fig. 8): training curves for gamma 0.1 / 0.7 / 0.9 under the
  penalty and the scaled reward. Scores are divided by R x decisions, so the
  two rewards share one axis (1 = the best possible cycle every cycle).
* ``grid`` (Fig. 5): random-action datasets of (s, a, r, s') tuples, split 10:1
  into train and test; for each (hidden layers, nodes, learning rate) a
  Q-network is fitted to the train split by DQN updates (minibatches, target
  network) and scored by the RMSE of its TD error on the test split.

Each study writes a CSV of its numbers and its figure into the output folder,
and refuses a folder that already holds them unless ``force`` replaces them.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
from pathlib import Path

import numpy as np

from twin.config import TwinConfig, config_to_dict
from twin.errors import TwinError
from twin.io import check_output_dir, output_folder, write_text_atomic
from twin.progress import bar
from twin.env.mdp import WorkCellMDP, n_actions, obs_names
from twin.errors import check_count, check_seed

__all__ = ["gamma_reward", "grid", "random_dataset", "grid_min_size", "GAMMAS", "REWARDS"]

GAMMAS = (0.1, 0.7, 0.9)
REWARDS = ("penalty", "scaled")
GRID_LAYERS = (1, 2)
GRID_NODES = (5, 10, 20)
GRID_LRS = (0.0005, 0.0025, 0.01)
GRID_SIZES = (10_000, 25_000)
GAMMA_REWARD_FILES = ("gamma_reward.csv", "fig8_gamma_reward.png")
GRID_FILES = ("grid.csv", "fig5_grid.png")


def _write_csv(path: Path, header: list[str], rows: list[list]) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    w.writerows(rows)
    write_text_atomic(path, buf.getvalue())


def _run_all(fn, jobs: list, desc: str, progress: bool) -> list:
    """``[fn(job) for job in jobs]`` on Ray, in order, with a bar of runs done."""
    from twin.parallel import map_jobs

    results = []
    with bar(len(jobs), desc, "run", progress) as b:
        for result in map_jobs(fn, jobs):
            results.append(result)
            b.update(1)
    return results


def _config_from_dict(data: dict) -> TwinConfig:
    from twin.config import config_from_dict  # the validated builder, also in worker processes

    return config_from_dict(data, "<study>")


# -- Fig. 8 -------------------------------------------------------------------------
def _train_one(args: tuple[dict, str, int, int, bool]) -> tuple[str, float, list[dict]]:
    from twin.experiments.train import train

    data, out, seed, episodes, force = args
    cfg = _config_from_dict(data)
    result = train(cfg, Path(out), seed=seed, episodes=episodes, progress=False, force=force)
    return cfg.rl.reward, cfg.dqn.gamma, result.rows


def gamma_reward(cfg: TwinConfig, out: Path, episodes: int | None = None, seed: int = 0,
                 force: bool = False, progress: bool = True) -> Path:
    """Train the 3 x 2 grid of (gamma, reward) for ``episodes`` each (default
    ``cfg.dqn.episodes``) into ``out/<reward>_gamma<gamma>``; returns the CSV path.

    An ``out`` that holds the study's CSV or figure, or a run folder that holds a
    run, is refused (before any training) unless ``force``.
    """
    from twin.experiments.runs import check_run_dir
    from twin.experiments.train import check_learner

    seed = check_seed(seed)
    episodes = check_count(cfg.dqn.episodes if episodes is None else episodes, "--episodes")
    check_learner(cfg)
    out = Path(out)
    runs = [(reward, gamma, out / f"{reward}_gamma{gamma}") for reward, gamma in itertools.product(REWARDS, GAMMAS)]
    for *_, run in runs:
        if run.exists():
            check_output_dir(run, "--out")
            check_run_dir(run, force=force, resumable=False)  # `twin study` has no --resume
    with output_folder(out, "--out", GAMMA_REWARD_FILES, force, "a gamma-reward study", "another twin study") as out:
        return _gamma_reward_into(cfg, out, runs, seed, episodes, force, progress)


def _gamma_reward_into(cfg: TwinConfig, out: Path, runs: list, seed: int, episodes: int, force: bool,
                       progress: bool) -> Path:
    jobs = []
    for reward, gamma, run in runs:
        c = dataclasses.replace(cfg, rl=dataclasses.replace(cfg.rl, reward=reward),
                                dqn=dataclasses.replace(cfg.dqn, gamma=gamma))
        jobs.append((config_to_dict(c), str(run), seed, episodes, force))
    results = _run_all(_train_one, jobs, "gamma-reward", progress)
    rows = []
    for reward, gamma, metrics in results:
        for m in metrics:
            rows.append([reward, gamma, m["episode"], m["score"], m["products"], m["robot_idle_s"],
                         m["human_idle_s"], m["epsilon"], m["loss"]])
    path = out / GAMMA_REWARD_FILES[0]
    _write_csv(path, ["reward", "gamma", "episode", "score", "products", "robot_idle_s", "human_idle_s",
                      "epsilon", "loss"], rows)
    _plot_gamma_reward(results, cfg, out / GAMMA_REWARD_FILES[1])
    return path


def _plot_gamma_reward(results, cfg: TwinConfig, path: Path) -> None:
    from twin.plotting import plt, save_figure

    fig, axes = plt.subplots(2, len(REWARDS), figsize=(11, 6.5), sharex=True)
    for reward, gamma, metrics in results:
        col = REWARDS.index(reward)
        ep = [m["episode"] for m in metrics]
        # decisions per episode ~ products + scrapped; normalise by R per decision
        norm = [m["score"] / (cfg.rl.reward_base * max(m["products"], 1)) for m in metrics]
        axes[0, col].plot(ep, norm, lw=1, label=f"gamma {gamma}")
        axes[1, col].plot(ep, [(m["robot_idle_s"] + m["human_idle_s"]) / 3600 for m in metrics], lw=1)
        axes[0, col].set_title(f"{reward} reward")
    axes[0, 0].set_ylabel("score / (R x products)")
    axes[1, 0].set_ylabel("idle [h]")
    for ax in axes[1]:
        ax.set_xlabel("episode")
    axes[0, 0].legend()
    save_figure(fig, path)


# -- Fig. 5 -------------------------------------------------------------------------
def random_dataset(cfg: TwinConfig, backend, size: int, seed: int) -> dict[str, np.ndarray]:
    """``size`` transitions under uniformly random actions, raw observations."""
    mdp = WorkCellMDP(cfg, backend, seed)
    rng = np.random.default_rng(seed)
    obs = np.zeros((size, len(obs_names(mdp.cfg))))
    nxt = np.zeros_like(obs)
    act = np.zeros(size, dtype=np.int64)
    rew = np.zeros(size)
    o = mdp.reset(0)
    for i in range(size):
        a = int(rng.integers(n_actions(mdp.cfg)))
        n, r, done = mdp.step(a)
        obs[i], act[i], rew[i], nxt[i] = o, a, r, n
        o = mdp.reset() if done else n
    return {"obs": obs, "actions": act, "rewards": rew, "next_obs": nxt}


def _fit_one(args) -> tuple[int, int, int, float, float]:
    import torch

    from twin.dqn.agent import DQNAgent
    from twin.dqn.normalize import MinMaxNormalizer

    data_cfg, size, layers, nodes, lr, data, steps, seed = args
    data = {k: np.array(v) for k, v in data.items()}  # Ray hands arrays over read-only
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    cfg = _config_from_dict(data_cfg)
    dcfg = dataclasses.replace(cfg.dqn, hidden=(nodes,) * layers, lr=lr)
    n = len(data["actions"])
    split = n * 10 // 11  # train : test = 10 : 1
    norm = MinMaxNormalizer(len(obs_names(cfg)))
    for x in data["obs"][:split]:
        norm.update(x)
    o, nx = norm(data["obs"]), norm(data["next_obs"])
    agent = DQNAgent(dcfg, len(obs_names(cfg)), n_actions(cfg))
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        idx = rng.integers(0, split, dcfg.batch_size)
        agent.train_step(o[idx], data["actions"][idx], data["rewards"][idx], nx[idx])
    with torch.no_grad():
        test = slice(split, n)
        q = agent.online(torch.from_numpy(o[test])).gather(
            1, torch.from_numpy(data["actions"][test]).unsqueeze(1)).squeeze(1)
        y = torch.from_numpy(data["rewards"][test]) + dcfg.gamma * agent.online(
            torch.from_numpy(nx[test])).max(1).values
        rmse = float(torch.sqrt(torch.mean((q - y) ** 2)))
    return size, layers, nodes, lr, rmse


def grid_min_size(cfg: TwinConfig) -> int:
    """The smallest dataset whose train split (10 of 11 parts) holds one ``dqn.batch_size`` minibatch."""
    return -(-11 * cfg.dqn.batch_size // 10)


def grid(cfg: TwinConfig, backend, out: Path, steps: int = 5000, seed: int = 0,
         sizes: tuple[int, ...] = GRID_SIZES, progress: bool = True, force: bool = False) -> Path:
    """The Fig. 5 grid search over datasets of ``sizes`` transitions, ``steps``
    gradient steps per network; returns the CSV path.

    An ``out`` that holds a grid study (its CSV or figure) is refused before any
    work unless ``force`` replaces it."""
    seed = check_seed(seed)
    steps = check_count(steps, "--steps")
    sizes = tuple(sizes)
    if not sizes:
        raise TwinError("--sizes needs at least one dataset size")
    low = grid_min_size(cfg)
    for s in sizes:
        if isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < low:
            raise TwinError(f"--sizes must be integers of at least {low} (the train split, 10 of 11 parts, must "
                            f"hold one dqn.batch_size = {cfg.dqn.batch_size} minibatch), got {s!r}")
    with output_folder(out, "--out", GRID_FILES, force, "a grid study", "another twin study") as out:
        return _grid_into(cfg, backend, out, steps, seed, sizes, progress)


def _grid_into(cfg: TwinConfig, backend, out: Path, steps: int, seed: int, sizes: tuple[int, ...],
               progress: bool) -> Path:
    datasets = {s: random_dataset(cfg, backend, s, seed + s) for s in sizes}
    data_cfg = config_to_dict(cfg)
    jobs = [(data_cfg, s, layers, nodes, lr, datasets[s], steps, seed)
            for s in sizes for layers in GRID_LAYERS for nodes in GRID_NODES for lr in GRID_LRS]
    results = _run_all(_fit_one, jobs, "grid", progress)
    path = out / GRID_FILES[0]
    _write_csv(path, ["dataset_size", "hidden_layers", "nodes", "lr", "test_rmse"], [list(r) for r in results])
    _plot_grid(results, sizes, out / GRID_FILES[1])
    return path


def _plot_grid(results, sizes, path: Path) -> None:
    from twin.plotting import plt, save_figure

    rows = [(layers, nodes) for layers in GRID_LAYERS for nodes in GRID_NODES]
    fig, axes = plt.subplots(1, len(sizes), figsize=(5 * len(sizes), 4), squeeze=False)
    for k, size in enumerate(sizes):
        m = np.full((len(rows), len(GRID_LRS)), np.nan)
        for s, layers, nodes, lr, rmse in results:
            if s == size:
                m[rows.index((layers, nodes)), GRID_LRS.index(lr)] = rmse
        ax = axes[0, k]
        im = ax.imshow(m, cmap="viridis_r")
        for i in range(m.shape[0]):
            for j in range(m.shape[1]):
                ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", color="w", fontsize=8)
        ax.set_xticks(range(len(GRID_LRS)), [str(lr) for lr in GRID_LRS])
        ax.set_yticks(range(len(rows)), [f"{layers}x{nodes}" for layers, nodes in rows])
        ax.set_xlabel("learning rate")
        ax.set_ylabel("hidden layers x nodes")
        ax.set_title(f"test RMSE, {size} transitions")
        fig.colorbar(im, ax=ax)
    save_figure(fig, path)
