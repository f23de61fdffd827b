"""``twin train``: the paper's DQN on the twin, top to bottom.

Seeding, environment, networks, the loop, logging, as in CleanRL's ``dqn.py``.
One training episode is one simulated day; after every transition one
gradient step is taken on a random minibatch (the paper's regime).

The run directory gets ``config.toml`` (fully resolved), ``run.json`` (seed,
backend, versions), ``metrics.csv`` (one row per episode) and the same scalars
as a TensorBoard event file (``events.out.tfevents.twin``, :mod:`twin.tensorboard`;
``tensorboard --logdir DIR``), ``checkpoint.safetensors``
(every ``dqn.checkpoint_every`` episodes and at the end, written atomically),
the trained greedy policy (``model.safetensors`` and ``policy.json``;
:mod:`twin.dqn.checkpoint`) and ``training.png`` (Fig. 6 panels).

The run directory is checked before any work (a file where a folder is meant,
a read-only parent), and held with an exclusive lock (``DIR/.lock``, flock)
for the whole run, so two runs never write into one folder. A folder that
already holds a run (a policy, a checkpoint or ``metrics.csv``) is
refused unless the call resumes it or ``force`` replaces it.

``--resume`` continues from the last checkpoint, with the same resolved config
(every key but ``dqn.episodes``; a difference is named key by key), seed and
backend. Everything a run depends on is in the checkpoint (networks, optimiser,
replay, normaliser, the exploration generator's state, the metrics so far) and
every episode's line randomness comes from (seed, episode), so a resumed run
ends with the same ``metrics.csv`` (the ``wall_s`` column aside, which is
wall-clock time) and the same weights as one that was never interrupted; and a
finished run resumed with more episodes ends as if it had been asked for them
from the start. Episodes end on a time limit (the end of the day), so every TD
target bootstraps.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import fcntl
import io
import json
import os
import platform
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from twin.config import SEED_MAX, TwinConfig, config_from_dict, config_to_dict, config_to_toml
from twin.errors import TwinError
from twin.io import check_output_dir, write_text_atomic
from twin.progress import bar
from twin.robot.backends import BACKENDS, make_backend
from twin.dqn.agent import DQNAgent
from twin.dqn.checkpoint import (CHECKPOINT_FILE, LEGACY_CHECKPOINT_FILE, LEGACY_POLICY_FILE, POLICY_MANIFEST,
                                 POLICY_WEIGHTS, Fields, load_checkpoint, save_checkpoint, save_policy)
from twin.dqn.policy import check_norm_bounds, network_shapes, policy_files
from twin.tensorboard import EVENT_FILE, ScalarLog
from twin.env.mdp import ActionMap, check_count, check_seed, n_actions, obs_names
from twin.dqn.normalize import MinMaxNormalizer
from twin.experiments.plots import training_curves
from twin.dqn.replay import ReplayBuffer

__all__ = ["train", "METRICS_HEADER", "TrainResult", "episode_epsilon", "check_run_dir", "check_learner",
           "check_checkpoint", "RUN_FILES", "LOCK_FILE"]

MAX_ENVS = 64
"""The most environment copies ``--envs`` may ask for."""
METRICS_HEADER = ("episode", "score", "products", "robot_idle_s", "human_idle_s", "energy_kwh", "defects", "epsilon",
                  "loss", "wall_s")
_NEW_METRICS = ("energy_kwh", "defects")
"""Metrics that checkpoints written before them lack (resumed, their rows show them empty)."""
RUN_FILES = (CHECKPOINT_FILE, POLICY_WEIGHTS, POLICY_MANIFEST, "metrics.csv", "run.json", "config.toml",
             "training.png", EVENT_FILE, LEGACY_CHECKPOINT_FILE, LEGACY_POLICY_FILE)
"""The files a run writes (and those of the earlier torch format); ``force`` deletes these, and nothing else."""
_RUN_MARKERS = (POLICY_MANIFEST, POLICY_WEIGHTS, CHECKPOINT_FILE, "metrics.csv", LEGACY_POLICY_FILE,
                LEGACY_CHECKPOINT_FILE)
LOCK_FILE = ".lock"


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


def _write_metrics(path: Path, rows: list[dict], audits: dict | None = None) -> None:
    """``metrics.csv``: one row of :data:`METRICS_HEADER` per episode; with ``audits``
    (physics audits on), the audit columns follow, filled where an episode was audited."""
    from twin.experiments.audit import AUDIT_COLUMNS

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(METRICS_HEADER + (AUDIT_COLUMNS if audits is not None else ()))
    for r in rows:
        row = [r["episode"], repr(r["score"]), r["products"], repr(r["robot_idle_s"]),
               repr(r["human_idle_s"]), "" if r["energy_kwh"] is None else repr(r["energy_kwh"]),
               "" if r["defects"] is None else r["defects"], repr(r["epsilon"]), repr(r["loss"]),
               f"{r['wall_s']:.3f}"]
        if audits is not None:
            found = audits.get(int(r["episode"]))
            row += [repr(found[c]) if found else "" for c in AUDIT_COLUMNS]
        w.writerow(row)
    write_text_atomic(path, buf.getvalue())


class _Events:
    """The run's TensorBoard event file (:mod:`twin.tensorboard`) of the same metrics: per
    episode (the step) ``train/score``, ``train/products``, ``train/idle_s`` (robot +
    operator) and each of them, ``train/energy_kwh``, ``train/defects``,
    ``train/epsilon``, ``train/loss``, and with audits ``audit/<drift>``; wall time
    ``start_time`` + the episodes' ``wall_s`` so far. Rows are only ever appended (an
    episode's audit comes in the round its row does), so each is encoded once."""

    def __init__(self, path: Path, start_time: float) -> None:
        self.log, self.clock, self.done = ScalarLog(path, start_time), start_time, 0

    def write(self, rows: list[dict], audits: dict | None) -> None:
        for r in rows[self.done:]:
            self.clock += r["wall_s"]
            scalars = {f"train/{k}": r[k] for k in ("score", "products", "robot_idle_s", "human_idle_s",
                                                     "energy_kwh", "defects", "epsilon", "loss")}
            scalars["train/idle_s"] = r["robot_idle_s"] + r["human_idle_s"]
            found = (audits or {}).get(int(r["episode"]))
            if found:
                scalars.update({f"audit/{k.removeprefix('audit_')}": v for k, v in found.items()})
            self.log.add(int(r["episode"]), self.clock, scalars)
        self.done = len(rows)
        self.log.flush()


def _started(out: Path) -> float:
    """When the run in ``out`` began [s since the epoch]: run.json's ``started_unix``
    (runs from before it: run.json's modification time)."""
    path = out / "run.json"
    try:
        value = json.loads(path.read_text(encoding="utf-8")).get("started_unix")
        if isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value):
            return float(value)
        return path.stat().st_mtime
    except (OSError, ValueError, TypeError, AttributeError):
        return time.time()


# -- the run directory ----------------------------------------------------------------
class _RunLock:
    """An exclusive, non-blocking ``flock`` on ``folder/.lock`` holding this PID; removed on exit."""

    def __init__(self, folder: Path) -> None:
        self.folder, self.path, self.fd = folder, folder / LOCK_FILE, -1

    def __enter__(self) -> "_RunLock":
        while True:
            try:
                fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            except OSError as exc:
                raise TwinError(f"--out {self.folder}: cannot create the lock file {self.path} "
                                f"({exc.strerror}); choose a writable folder") from None
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise TwinError(f"--out {self.folder} is in use by another training run (PID {holder}); wait "
                                "for it to finish or choose another --out") from None
            except OSError as exc:
                os.close(fd)
                raise TwinError(f"--out {self.folder}: cannot lock {self.path} ({exc.strerror}); choose a folder "
                                "on a local file system") from None
            try:  # the holder before us may have removed the file while we waited: lock the one on disk
                on_disk = os.stat(self.path)
                mine = os.fstat(fd)
                if (on_disk.st_dev, on_disk.st_ino) == (mine.st_dev, mine.st_ino):
                    break
            except FileNotFoundError:
                pass
            os.close(fd)
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        os.close(self.fd)


def check_run_dir(out: Path, resume: bool = False, force: bool = False, resumable: bool = True) -> None:
    """Refuse to start a fresh run in ``out`` if it holds one, unless ``force``; refuse
    to resume one without a checkpoint. Touches nothing. ``resumable=False`` (a caller
    with no ``--resume``, as ``twin study``) leaves resuming out of the advice."""
    out = Path(out)
    if resume:
        if not (out / CHECKPOINT_FILE).is_file():
            raise TwinError(f"nothing to resume in {out}: no {CHECKPOINT_FILE}; start without --resume "
                            "(with --force to replace what is there)")
        return
    found = [name for name in _RUN_MARKERS if (out / name).exists()]
    if found and not force:
        how = "pass --resume to continue it, --force to replace it" if CHECKPOINT_FILE in found and resumable \
            else "pass --force to replace it"
        raise TwinError(f"--out {out} already holds a training run ({', '.join(found)}); {how}, or choose "
                        "another --out")


def _flat(value: object, prefix: str = "") -> dict[str, object]:
    """A nested config dict as ``{"dqn.lr": 0.0025, "operators[0].id": 1, ...}``."""
    if isinstance(value, dict):
        out: dict[str, object] = {}
        for k, v in value.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(value, (list, tuple)) and value and all(isinstance(v, dict) for v in value):
        out = {}
        for i, v in enumerate(value):
            out.update(_flat(v, f"{prefix}[{i}]"))
        return out
    return {prefix: list(value) if isinstance(value, tuple) else value}


def _shown(value: object) -> str:
    return "nothing (no such key)" if value is _ABSENT else json.dumps(value)


_ABSENT = object()


def _check_resume(ck: dict, cfg: TwinConfig, seed: int, backend_name: str, path: Path) -> None:
    """Refuse a checkpoint made with another config (every key but ``dqn.episodes``), seed or backend."""
    if ck["seed"] != seed:
        raise TwinError(f"checkpoint {path} was trained with seed {ck['seed']}, this run's seed is {seed}; "
                        f"resume with --seed {ck['seed']} or start a new --out")
    if ck["backend"] != backend_name:
        raise TwinError(f"checkpoint {path} was trained with backend {ck['backend']}, this run's is "
                        f"{backend_name}; resume with --backend {ck['backend']} or start a new --out")
    # the stored config with today's defaults for keys added since it was written
    stored = _flat(config_to_dict(config_from_dict(tomllib.loads(ck["config_toml"]), str(path))))
    current = _flat(config_to_dict(cfg))
    keys = list(current) + [k for k in stored if k not in current]  # the config's order
    differ = [k for k in keys if k != "dqn.episodes" and stored.get(k, _ABSENT) != current.get(k, _ABSENT)]
    if differ:
        k = differ[0]
        more = f" (and {len(differ) - 1} more keys: {', '.join(differ[1:4])}{', ...' if len(differ) > 4 else ''})" \
            if len(differ) > 1 else ""
        raise TwinError(f"checkpoint {path} was trained with {k} = {_shown(stored.get(k, _ABSENT))}, the config "
                        f"says {_shown(current.get(k, _ABSENT))}{more}; resume with the same config or start a "
                        "new --out")


def check_checkpoint(ck: dict, path: Path) -> TwinConfig:
    """Check every field of a loaded checkpoint (:class:`Fields`); returns the config it was trained with.

    The config is valid TOML that loads as a config; the episode count is within it
    and matches the metrics, one row of :data:`METRICS_HEADER` per episode done; the
    networks and Adam moments have the config's shapes, finite; the replay memory's
    arrays agree with each other, its size and write position; the normaliser's
    bounds are finite and ordered; the generator states are ones numpy and torch accept."""
    f = Fields("checkpoint", path, "restore the file, or start the run afresh with --force")
    text = f.string(f.get(ck, "config_toml"), "config_toml")
    try:
        stored = config_from_dict(tomllib.loads(text), f"checkpoint {path} config_toml")
    except tomllib.TOMLDecodeError as exc:
        f.fail("config_toml", f"is not valid TOML ({' '.join(str(exc).split())})")
    except TwinError as exc:
        f.fail("config_toml", f"does not load as a config ({' '.join(str(exc).split())})")
    done = f.integer(f.get(ck, "episode"), "episode", 0, stored.dqn.episodes)
    f.integer(f.get(ck, "seed"), "seed", 0, SEED_MAX)
    f.string(f.get(ck, "backend"), "backend")
    if "envs" in ck:  # checkpoints before --envs played one copy
        f.integer(ck["envs"], "envs", 1, MAX_ENVS)

    n_act, n_obs = n_actions(stored), len(obs_names(stored))
    shapes = network_shapes(stored.dqn.hidden, n_act, n_obs)
    agent = f.dict(f.get(ck, "agent"), "agent", ("online", "target", "adam_m", "adam_v", "train_steps"))
    for net in ("online", "target"):
        f.state_dict(agent[net], f"agent.{net}", shapes)
    for moment in ("adam_m", "adam_v"):
        tensors = f.list(agent[moment], f"agent.{moment}", len(shapes))
        for i, (t, shape) in enumerate(zip(tensors, shapes.values())):
            f.tensor(t, f"agent.{moment}[{i}]", torch.float64, shape)
            f.check(moment == "adam_m" or bool((t >= 0).all()), f"agent.{moment}[{i}]", "must not be negative")
    f.integer(agent["train_steps"], "agent.train_steps", 0)

    cap = stored.dqn.replay_size
    rep = f.dict(f.get(ck, "replay"), "replay", ("obs", "next_obs", "actions", "rewards", "size", "pos"))
    n = f.integer(rep["size"], "replay.size", 0, cap)
    for key in ("obs", "next_obs"):
        f.tensor(rep[key], f"replay.{key}", torch.float64, (n, n_obs))
    f.tensor(rep["rewards"], "replay.rewards", torch.float64, (n,))
    actions = f.tensor(rep["actions"], "replay.actions", torch.int64, (n,))
    f.check(not n or (0 <= int(actions.min()) and int(actions.max()) < n_act), "replay.actions",
            f"must be actions in 0 .. {n_act - 1}")
    if n < cap:
        f.integer(rep["pos"], "replay.pos", n, n)  # not yet wrapped around: writing goes on after the last
    else:
        f.integer(rep["pos"], "replay.pos", 0, cap - 1)

    norm = f.dict(f.get(ck, "norm"), "norm", ("low", "high"))
    check_norm_bounds(f, norm["low"], norm["high"], "norm.low", "norm.high", obs_names(stored))

    state = f.get(ck, "rng")
    try:
        np.random.default_rng(0).bit_generator.state = state
    except Exception as exc:  # noqa: BLE001  (numpy: ValueError, TypeError, KeyError, OverflowError, ...)
        f.fail("rng", f"is not a numpy PCG64 generator state ({' '.join(str(exc).split())[:120]})")
    template = torch.get_rng_state()
    t_rng = f.tensor(f.get(ck, "torch_rng"), "torch_rng", torch.uint8, tuple(template.shape))
    try:
        torch.set_rng_state(t_rng)
    except Exception as exc:  # noqa: BLE001  (torch's own check of its generator state)
        f.fail("torch_rng", f"is not a torch generator state ({' '.join(str(exc).split())[:120]})")
    finally:
        torch.set_rng_state(template)

    rows = f.list(f.get(ck, "metrics"), "metrics")
    f.check(len(rows) == done, "metrics", f"must hold one row per episode done ({done}), holds {len(rows)}")
    for i, row in enumerate(rows):
        name = f"metrics[{i}]"
        f.dict(row, name, METRICS_HEADER if isinstance(row, dict) and "energy_kwh" in row
               else tuple(k for k in METRICS_HEADER if k not in _NEW_METRICS))
        if row.get("energy_kwh") is not None:
            f.number(row["energy_kwh"], f"{name}.energy_kwh", 0.0)
            f.integer(row["defects"], f"{name}.defects", 0)
        f.integer(row["episode"], f"{name}.episode", i, i)
        f.integer(row["products"], f"{name}.products", 0)
        f.number(row["score"], f"{name}.score")
        for key in ("robot_idle_s", "human_idle_s", "loss", "wall_s"):
            f.number(row[key], f"{name}.{key}", 0.0)
        f.number(row["epsilon"], f"{name}.epsilon", 0.0, 1.0)
    return stored


def _run_json(seed: int, backend_name: str, episodes: int, started: float | None = None) -> str:
    return json.dumps({
        "seed": seed, "backend": backend_name, "episodes": episodes,
        "started_unix": time.time() if started is None else started,
        "python": platform.python_version(), "torch": torch.__version__,
        "numpy": np.__version__, "mujoco": __import__("mujoco").__version__,
        "machine": platform.machine(),
    }, indent=2)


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
                  f"the physics beyond {tol:g}: {', '.join(past)} (rl.audit_tolerance; README, \"Physics "
                  "audits\")", file=sys.stderr, flush=True)
        return drift


def checkpoint_files(state: dict) -> tuple[dict, dict]:
    """A run's state (the nested dict :func:`check_checkpoint` checks) as the JSON metadata and the
    named tensors of :func:`twin.dqn.checkpoint.save_checkpoint`. Every part that is there is
    written, and nothing else: a part missing here is missing in the file, for the checks to name."""
    agent, replay, norm = state.get("agent", {}), state.get("replay", {}), state.get("norm", {})
    tensors: dict[str, object] = {"torch_rng": state["torch_rng"]} if "torch_rng" in state else {}
    for net in ("online", "target"):
        tensors.update({f"agent.{net}.{k}": v for k, v in agent.get(net, {}).items()})
    for moment in ("adam_m", "adam_v"):
        tensors.update({f"agent.{moment}.{i}": t for i, t in enumerate(agent.get(moment, []))})
    tensors.update({f"replay.{k}": replay[k] for k in ("obs", "next_obs", "actions", "rewards") if k in replay})
    tensors.update({f"norm.{k}": v for k, v in norm.items()})
    meta = {k: v for k, v in state.items() if k not in ("agent", "replay", "norm", "torch_rng")}
    meta["agent"] = {k: v for k, v in agent.items() if k not in ("online", "target", "adam_m", "adam_v")}
    meta["replay"] = {k: v for k, v in replay.items() if k in ("size", "pos")}
    if "audits" in state:
        meta["audits"] = {str(k): v for k, v in state["audits"].items()}
    return meta, tensors


def checkpoint_state(meta: dict, tensors: dict) -> dict:
    """The nested run state of a checkpoint's metadata and tensors (the inverse of
    :func:`checkpoint_files`); a part missing from the file is missing here, for
    :func:`check_checkpoint` to name."""
    state = {k: v for k, v in meta.items() if k not in ("agent", "replay", "format")}

    def part(prefix: str) -> dict:
        return {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}

    def listed(prefix: str) -> list:
        found = part(prefix)
        return [found[str(i)] for i in range(len(found))] if set(found) == {str(i) for i in range(len(found))} \
            else found

    agent = meta.get("agent") if isinstance(meta.get("agent"), dict) else {}
    replay = meta.get("replay") if isinstance(meta.get("replay"), dict) else {}
    state["agent"] = {"online": part("agent.online."), "target": part("agent.target."),
                      "adam_m": listed("agent.adam_m."), "adam_v": listed("agent.adam_v."), **agent}
    state["replay"] = {**part("replay."), **replay}
    state["norm"] = part("norm.")
    if "torch_rng" in tensors:
        state["torch_rng"] = tensors["torch_rng"]
    return state


def check_learner(cfg: TwinConfig) -> None:
    """Refuse a config that the loader would refuse (e.g. a minibatch larger than the replay
    memory), also when it was built in code with ``dataclasses.replace``: the config's own
    validation, run again."""
    config_from_dict(config_to_dict(cfg), "given to train")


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
    if backend_name not in BACKENDS:
        raise TwinError(f"unknown backend {backend_name!r}; use one of {', '.join(BACKENDS)}")
    if resume and force:
        raise TwinError("--resume continues a run and --force replaces it; give one of them")
    out = Path(out)
    if resume and not out.is_dir():
        check_run_dir(out, resume=True)
    created = not out.exists()
    out = check_output_dir(out, "--out")
    try:
        with _RunLock(out):
            return _train_locked(cfg, out, backend_name, seed, resume, episodes, progress, stop_after, force, envs)
    finally:
        if created:
            with contextlib.suppress(OSError):  # only succeeds if nothing was written
                out.rmdir()


def _train_locked(cfg: TwinConfig, out: Path, backend_name: str, seed: int, resume: bool, asked: int | None,
                  progress: bool, stop_after: int | None, force: bool, envs: int) -> TrainResult:
    check_run_dir(out, resume, force)
    ckpt_path = out / CHECKPOINT_FILE
    ck = None
    episodes = cfg.dqn.episodes if asked is None else asked
    if resume:
        ck = checkpoint_state(*load_checkpoint(ckpt_path))
        planned = check_checkpoint(ck, ckpt_path).dqn.episodes
        _check_resume(ck, cfg, seed, backend_name, ckpt_path)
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
        rows = [{**dict.fromkeys(_NEW_METRICS), **r} for r in ck["metrics"]]
        audits = {int(k): dict(v) for k, v in ck.get("audits", {}).items()}
        start = int(ck["episode"])
        if planned != episodes:  # an extended (or explicitly shortened) run
            write_text_atomic(out / "config.toml", config_to_toml(cfg))
            try:
                meta = json.loads((out / "run.json").read_text(encoding="utf-8"))
                meta["episodes"] = episodes
                write_text_atomic(out / "run.json", json.dumps(meta, indent=2))
            except (OSError, ValueError, TypeError):
                write_text_atomic(out / "run.json", _run_json(seed, backend_name, episodes, _started(out)))
    else:
        if force:
            for name in RUN_FILES:
                with contextlib.suppress(FileNotFoundError):
                    (out / name).unlink()
        write_text_atomic(out / "config.toml", config_to_toml(cfg))
        write_text_atomic(out / "run.json", _run_json(seed, backend_name, episodes))
    events = _Events(out / EVENT_FILE, _started(out))

    def write_logs() -> None:
        _write_metrics(out / "metrics.csv", rows, audits if audit_on else None)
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
                for k in live:
                    obs[k] = collector.reset(k, first + k)
                    norm.update(obs[k])
                    score[k], loss_sum[k], n_loss[k] = 0.0, 0.0, 0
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
                        loss = learn(obs[k], actions[k], reward, next_obs)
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
    finally:
        collector.close()
    return TrainResult(rows, out, steps, time.perf_counter() - t_run)

