"""``twin train``: the paper's DQN on the twin, top to bottom.

Seeding, environment, networks, the loop, logging, as in CleanRL's ``dqn.py``.
One training episode is one simulated day; after every transition one
gradient step is taken on a random minibatch (the paper's regime).

The run folder (what is written there, and how a run resumes from it) is
:mod:`twin.experiments.runs`. It is checked before any work (a file where a folder
is meant, a read-only parent) and held with an exclusive lock
(:class:`twin.io.FolderLock`) for the whole run, so two runs never write into one folder.

``--resume`` continues from the last checkpoint, with the same resolved config
(every key but ``dqn.episodes``), seed and backend. Everything a run depends on is
in the checkpoint (networks, optimiser, replay, normaliser, the exploration
generator's state, the metrics so far) and every episode's line randomness comes
from (seed, episode), so a resumed run ends with the same ``metrics.csv`` (the
``wall_s`` column aside, which is wall-clock time) and the same weights as one that
was never interrupted; and a finished run resumed with more episodes ends as if it
had been asked for them from the start. Episodes end on a time limit (the end of the
day), so every TD target bootstraps.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from twin.config import TwinConfig, config_from_dict, config_to_dict, config_to_toml
from twin.dqn.agent import DQNAgent
from twin.dqn.checkpoint import CHECKPOINT_FILE, POLICY_MANIFEST, load_checkpoint, save_checkpoint, save_policy
from twin.dqn.normalize import MinMaxNormalizer
from twin.dqn.policy import policy_files
from twin.dqn.replay import ReplayBuffer
from twin.env.mdp import ActionMap, n_actions, obs_names
from twin.errors import TwinError, check_count, check_seed
from twin.experiments.plots import training_curves
from twin.experiments.runs import (MAX_ENVS, METRICS_HEADER, NEW_METRICS, RunEvents, check_checkpoint,
                                   check_resume, check_run_dir, check_run_options, checkpoint_files, checkpoint_state,
                                   locked_run_dir, run_json, start_fresh, started_unix, write_metrics)
from twin.io import write_text_atomic
from twin.progress import bar
from twin.robot.backends import make_backend
from twin.tensorboard import EVENT_FILE

__all__ = ["train", "TrainResult", "episode_epsilon", "check_learner", "METRICS_HEADER"]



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


class _Auditor:
    """Runs :func:`twin.experiments.audit.audit_shift` with the current greedy policy
    and warns on stderr when a drift is beyond ``rl.audit_tolerance``."""

    def __init__(self, cfg: TwinConfig, seed: int, agent: DQNAgent, norm: MinMaxNormalizer) -> None:
        from twin.dqn.policy import PolicyController
        from twin.robot.backends import CalibratedBackend, PhysicsBackend

        self.cfg, self.seed = cfg, seed
        self.calibrated, self.physics = CalibratedBackend(cfg), PhysicsBackend(cfg)
        self.policy = PolicyController(agent.online, norm, ActionMap.of(cfg, self.calibrated.table), "training",
                                       cfg.rl.action_repeat, obs_names(cfg))

    def __call__(self, episode: int) -> dict:
        import sys

        from twin.experiments.audit import audit_shift

        drift = audit_shift(self.cfg, self.calibrated, self.physics, self.policy, self.seed, episode)
        tol = self.cfg.rl.audit_tolerance
        past = [f"{k[6:]} {v:+.3f}" for k, v in drift.items() if not np.isfinite(v) or abs(v) > tol]
        if past:
            print(f"twin: warning: the physics audit after episode {episode} finds the calibrated backend off "
                  f"the physics beyond {tol:g}: {', '.join(past)} (rl.audit_tolerance; docs/learning.md, \"Physics "
                  "audits\")", file=sys.stderr, flush=True)
        return drift


def check_learner(cfg: TwinConfig) -> None:
    """Refuse a config that the loader would refuse (e.g. a minibatch larger than the replay
    memory), also when it was built in code with ``dataclasses.replace``: the config's own
    validation, run again; and a ``rl.reward_reference`` that names no controller."""
    config_from_dict(config_to_dict(cfg), "given to train")
    if cfg.rl.reward_reference:
        from twin.env.mdp import reference_controller
        from twin.robot.backends import cycle_table

        reference_controller(cfg, cycle_table(cfg))


def train(cfg: TwinConfig, out: Path, backend_name: str = "calibrated", seed: int = 0,
          resume: bool = False, episodes: int | None = None, progress: bool = True,
          stop_after: int | None = None, force: bool = False, envs: int = 1) -> TrainResult:
    """Train a DQN for ``episodes`` (default ``cfg.dqn.episodes``) into run directory ``out``.

    ``envs`` copies of the environment feed the one learner (:mod:`twin.env.workers`;
    more than one run as Ray actors, so a physics backend simulates ``envs`` cycles at
    once); a run resumes only with the ``envs`` it was started with.

    ``out`` must not hold another run unless ``resume`` continues it or ``force``
    deletes its files (:data:`RUN_FILES`) and starts afresh. A resumed run goes on
    to ``episodes`` if given (more than are done extends a finished run), else to
    the larger of its planned episodes and ``cfg.dqn.episodes``, so that a config
    never shortens it unasked. Every argument is checked before ``out`` is
    created, and a folder created here is removed again if the call fails before
    writing into it.

    ``stop_after`` ends the process's work after that many episodes of this call
    (to test resumption); the run directory is then as a crash would leave it.
    """
    seed = check_seed(seed)
    if episodes is not None:
        episodes = check_count(episodes, "--episodes")
    if isinstance(envs, bool) or not isinstance(envs, int) or not 1 <= envs <= MAX_ENVS:
        raise TwinError(f"--envs must be a whole number from 1 to {MAX_ENVS}, got {envs!r}")
    check_learner(cfg)
    check_run_options(backend_name, resume, force)
    with locked_run_dir(out, resume) as folder:
        return _train_locked(cfg, folder, backend_name, seed, resume, episodes, progress, stop_after, force, envs)


def _train_locked(cfg: TwinConfig, out: Path, backend_name: str, seed: int, resume: bool, asked: int | None,
                  progress: bool, stop_after: int | None, force: bool, envs: int) -> TrainResult:
    check_run_dir(out, resume, force)
    ckpt_path = out / CHECKPOINT_FILE
    ck = None
    episodes = cfg.dqn.episodes if asked is None else asked
    if resume:
        ck = checkpoint_state(*load_checkpoint(ckpt_path))
        if ck.get("algo", "dqn") != "dqn":
            raise TwinError(f"checkpoint {ckpt_path} was trained with --algo {ck['algo']}; resume it with --algo "
                            f"{ck['algo']} or start a new --out")
        planned = check_checkpoint(ck, ckpt_path).dqn.episodes
        check_resume(ck, cfg, seed, backend_name, ckpt_path)
        if int(ck.get("envs", 1)) != envs:
            raise TwinError(f"checkpoint {ckpt_path} was trained with --envs {ck.get('envs', 1)}, this run asks for "
                            f"{envs}; resume with --envs {ck.get('envs', 1)} (the copies' transitions interleave "
                            "by their number) or start a new --out")
        done = int(ck["episode"])
        if asked is None:  # never shorten a run because a config says fewer episodes
            episodes = max(planned, cfg.dqn.episodes)
        if episodes < done:
            raise TwinError(f"the run in {out} has {done} episodes done, more than the {episodes} asked for; "
                            f"resume with --episodes N, N > {done}, to extend it")
        if episodes == done and (out / POLICY_MANIFEST).is_file():
            raise TwinError(f"the run in {out} is finished ({done} episodes); resume with --episodes N, "
                            f"N > {done}, to extend it")
    cfg = dataclasses.replace(cfg, dqn=dataclasses.replace(cfg.dqn, episodes=episodes))

    # -- seeding ------------------------------------------------------------------
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)

    # -- environments ---------------------------------------------------------------
    from twin.env.workers import make_envs

    if envs > 1:
        make_backend(backend_name, cfg)  # sweeps any table the copies need, once, here
    collector = make_envs(cfg, backend_name, seed, envs)

    # -- networks, memory, normaliser -------------------------------------------------
    n_obs = len(obs_names(cfg))
    agent = DQNAgent(cfg.dqn, n_obs, n_actions(cfg))
    replay = ReplayBuffer(cfg.dqn.replay_size, n_obs)
    norm = MinMaxNormalizer(n_obs)
    rows: list[dict] = []
    audits: dict[int, dict] = {}
    audit_on = cfg.rl.audit_every > 0 and backend_name == "calibrated"
    start = 0

    if ck is not None:
        agent.load(ck["agent"])
        replay.load({k: (v.numpy() if isinstance(v, torch.Tensor) else v) for k, v in ck["replay"].items()})
        norm.load({k: v.numpy() for k, v in ck["norm"].items()})
        rng.bit_generator.state = ck["rng"]
        torch.set_rng_state(ck["torch_rng"])
        rows = [{**dict.fromkeys(NEW_METRICS), **r} for r in ck["metrics"]]
        audits = {int(k): dict(v) for k, v in ck.get("audits", {}).items()}
        start = int(ck["episode"])
        if planned != episodes:  # an extended (or explicitly shortened) run
            write_text_atomic(out / "config.toml", config_to_toml(cfg))
            try:
                meta = json.loads((out / "run.json").read_text(encoding="utf-8"))
                meta["episodes"] = episodes
                write_text_atomic(out / "run.json", json.dumps(meta, indent=2))
            except (OSError, ValueError, TypeError):
                write_text_atomic(out / "run.json", run_json(seed, backend_name, episodes, started_unix(out)))
    else:
        start_fresh(out, cfg, force)
        write_text_atomic(out / "run.json", run_json(seed, backend_name, episodes))
    events = RunEvents(out / EVENT_FILE, started_unix(out))

    def write_logs() -> None:
        write_metrics(out / "metrics.csv", rows, audits if audit_on else None)
        events.write(rows, audits if audit_on else None)

    write_logs()
    auditor = _Auditor(cfg, seed, agent, norm) if audit_on else None

    def checkpoint(next_episode: int) -> None:
        save_checkpoint(ckpt_path, *checkpoint_files({
            "episode": next_episode, "seed": seed, "backend": backend_name, "envs": envs,
            "config_toml": config_to_toml(cfg),
            "agent": agent.state(), "replay": replay.state(), "norm": norm.state(),
            "rng": rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "metrics": rows, "audits": audits,
        }))

    # -- the loop -----------------------------------------------------------------
    batch = cfg.dqn.batch_size
    n_step = cfg.dqn.n_step
    t_run, steps = time.perf_counter(), 0

    def learn(obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray) -> float | None:
        norm.update(next_obs)
        replay.add(obs, action, reward, next_obs)
        if len(replay) < batch:
            return None
        idx = replay.sample(rng, batch)
        return agent.train_step(norm(replay.obs[idx]), replay.actions[idx], replay.rewards[idx],
                                norm(replay.next_obs[idx]))

    # A round plays episodes [first, first + copies) at once, one per copy; each tick every copy
    # still in its episode acts (in copy order), all of them step, and each transition is learnt
    # from in copy order. With one copy this is the plain loop, step for step.
    try:
        with bar(episodes, "train", unit="ep", progress=progress, initial=start) as pbar:
            first = start
            while first < episodes:
                t_round = time.perf_counter()
                live = list(range(min(len(collector), episodes - first)))
                obs, score, loss_sum, n_loss, wall = {}, {}, {}, {}, {}
                pending: dict[int, list] = {}  # n-step returns: the copy's last n - 1 (obs, action, reward)
                for k in live:
                    obs[k] = collector.reset(k, first + k)
                    norm.update(obs[k])
                    score[k], loss_sum[k], n_loss[k] = 0.0, 0.0, 0
                    pending[k] = []
                while live:
                    actions = {}
                    for k in live:
                        if rng.random() < episode_epsilon(cfg, first + k):
                            actions[k] = int(rng.integers(agent.n_actions))
                        else:
                            actions[k] = agent.greedy(norm(obs[k]))
                    stepped = collector.step(actions)
                    for k in list(live):
                        next_obs, reward, done = stepped[k]
                        if n_step == 1:
                            loss = learn(obs[k], actions[k], reward, next_obs)
                        else:
                            window = pending[k]
                            window.append((obs[k], actions[k], reward))
                            loss = None
                            if len(window) == n_step:
                                ret = sum(cfg.dqn.gamma ** i * r for i, (_, _, r) in enumerate(window))
                                loss = learn(window[0][0], window[0][1], ret, next_obs)
                                window.pop(0)
                            else:
                                norm.update(next_obs)
                            if done:
                                window.clear()  # the episode's last n - 1 decisions start no transition
                        if loss is not None:
                            loss_sum[k] += loss
                            n_loss[k] += 1
                        obs[k] = next_obs
                        score[k] += reward
                        steps += 1
                        if done:
                            live.remove(k)
                            wall[k] = time.perf_counter() - t_round

                # -- logging --------------------------------------------------------
                for k in sorted(score):
                    episode = first + k
                    row = {"episode": episode, "score": score[k], **collector.summary(k),
                           "epsilon": episode_epsilon(cfg, episode), "loss": loss_sum[k] / max(n_loss[k], 1),
                           "wall_s": wall[k]}
                    rows.append({key: row[key] for key in METRICS_HEADER})
                    pbar.set_postfix_str(f"score={row['score']:.0f}, products={row['products']}, "
                                         f"idle={row['robot_idle_s'] + row['human_idle_s']:.0f}s")
                    pbar.update(1)
                if auditor is not None:
                    for k in sorted(score):
                        if (first + k + 1) % cfg.rl.audit_every == 0:
                            audits[first + k] = auditor(first + k)
                write_logs()
                done_before, first = first, first + len(score)
                last = first == episodes
                if first // cfg.dqn.checkpoint_every > done_before // cfg.dqn.checkpoint_every or last:
                    checkpoint(first)
                if stop_after is not None and first - start >= stop_after and not last:
                    break
            else:
                save_policy(out, *policy_files(agent.online, norm, cfg))
                training_curves(rows, out / "training.png",
                                title=f"DQN {list(cfg.dqn.hidden)}, {cfg.rl.reward} reward")
                events.finish(cfg, seed, backend_name, rows, out / "training.png")
    finally:
        collector.close()
    return TrainResult(rows, out, steps, time.perf_counter() - t_run)

