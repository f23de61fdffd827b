"""A training run's folder: what ``twin train`` writes there, and how a run resumes from it.

The folder gets ``config.toml`` (fully resolved), ``run.json`` (seed, backend, versions),
``metrics.csv`` (one row per episode), the same scalars as a TensorBoard event file
(``events.out.tfevents.twin``, :mod:`twin.tensorboard`), ``checkpoint.safetensors`` (every
``dqn.checkpoint_every`` episodes and at the end) and, when the run is done, the policy
(``model.safetensors`` + ``policy.json``, :mod:`twin.dqn.checkpoint`) and ``training.png``.

A folder that already holds a run (a policy, a checkpoint or ``metrics.csv``) is refused
unless the call resumes it or ``force`` replaces it. A checkpoint is checked field by field
(:func:`check_checkpoint`) and resumed only with the same resolved config (every key but
``dqn.episodes``; a difference is named key by key), seed and backend.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import platform
import time
import tomllib
from pathlib import Path

import numpy as np
import torch

from twin.config import TwinConfig, config_from_dict, config_to_dict
from twin.dqn.checkpoint import (CHECKPOINT_FILE, LEGACY_CHECKPOINT_FILE, LEGACY_POLICY_FILE, POLICY_MANIFEST,
                                 POLICY_WEIGHTS, Fields)
from twin.dqn.policy import check_norm_bounds, network_shapes
from twin.env.mdp import n_actions, obs_names
from twin.errors import SEED_MAX, TwinError
from twin.io import FolderLock, check_output_dir, write_text_atomic
from twin.tensorboard import EVENT_FILE, ScalarLog

__all__ = ["check_run_options", "locked_run_dir", "start_fresh", "METRICS_HEADER", "RUN_FILES", "RUN_MARKERS", "MAX_ENVS",
           "check_run_dir", "check_checkpoint", "check_resume", "checkpoint_files", "checkpoint_state", "write_metrics", "RunEvents", "run_json",
           "started_unix", "NEW_METRICS"]


MAX_ENVS = 64
"""The most environment copies ``--envs`` may ask for."""


METRICS_HEADER = ("episode", "score", "products", "robot_idle_s", "human_idle_s", "energy_kwh", "defects", "epsilon",
                  "loss", "wall_s")


NEW_METRICS = ("energy_kwh", "defects")
"""Metrics that checkpoints written before them lack (resumed, their rows show them empty)."""


RUN_FILES = (CHECKPOINT_FILE, POLICY_WEIGHTS, POLICY_MANIFEST, "metrics.csv", "run.json", "config.toml",
             "training.png", EVENT_FILE, LEGACY_CHECKPOINT_FILE, LEGACY_POLICY_FILE)
"""The files a run writes (and those of the earlier torch format); ``force`` deletes these, and nothing else."""


RUN_MARKERS = (POLICY_MANIFEST, POLICY_WEIGHTS, CHECKPOINT_FILE, "metrics.csv", LEGACY_POLICY_FILE,
                LEGACY_CHECKPOINT_FILE)


def write_metrics(path: Path, rows: list[dict], audits: dict | None = None) -> None:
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


class RunEvents:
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

    def finish(self, cfg: TwinConfig, seed: int, backend_name: str, rows: list[dict], plot: Path) -> None:
        """At the end of the run: its hyper-parameters with its final figures (the mean of the
        last tenth of the episodes: ``final/score``, ``final/products``, ``final/idle_s``) for
        TensorBoard's HPARAMS tab, and the training plot ``plot`` as the image ``training``."""
        from PIL import Image

        tail = rows[-max(1, len(rows) // 10):]
        final = {f"final/{k}": float(np.mean([r[k] for r in tail])) for k in ("score", "products")}
        final["final/idle_s"] = float(np.mean([r["robot_idle_s"] + r["human_idle_s"] for r in tail]))
        hparams = {"seed": seed, "backend": backend_name, "reward": cfg.rl.reward, "action": cfg.rl.action,
                   "hidden": str(list(cfg.dqn.hidden)), "lr": cfg.dqn.lr, "gamma": cfg.dqn.gamma,
                   "epsilon_decay": cfg.dqn.epsilon_decay, "batch_size": cfg.dqn.batch_size,
                   "target_sync": cfg.dqn.target_sync, "episodes": cfg.dqn.episodes,
                   "action_repeat": cfg.rl.action_repeat}
        step = int(rows[-1]["episode"]) if rows else 0
        self.log.set_hparams(hparams, final, step, self.clock)
        with Image.open(plot) as img:
            width, height = img.size
        self.log.add_image("training", step, self.clock, plot.read_bytes(), height, width)
        self.log.flush()


def started_unix(out: Path) -> float:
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


def check_run_options(backend_name: str, resume: bool, force: bool) -> None:
    """Refuse an unknown backend, and ``--resume`` with ``--force``, before a training run starts."""
    from twin.robot.backends import BACKENDS

    if backend_name not in BACKENDS:
        raise TwinError(f"unknown backend {backend_name!r}; use one of {', '.join(BACKENDS)}")
    if resume and force:
        raise TwinError("--resume continues a run and --force replaces it; give one of them")


@contextlib.contextmanager
def locked_run_dir(out: Path | str, resume: bool):
    """The run folder ``out``, checked as ``--out``, made if missing and locked for one
    training run; a folder made here is removed again if nothing was written into it."""
    out = Path(out)
    if resume and not out.is_dir():
        check_run_dir(out, resume=True)
    created = not out.exists()
    out = check_output_dir(out, "--out")
    try:
        with FolderLock(out, "--out", "another training run"):
            yield out
    finally:
        if created:
            with contextlib.suppress(OSError):  # only succeeds if nothing was written
                out.rmdir()


def start_fresh(out: Path, cfg: TwinConfig, force: bool) -> None:
    """A new run in ``out``: with ``force`` the earlier run's files go first; then its ``config.toml``."""
    from twin.config import config_to_toml

    if force:
        for name in RUN_FILES:
            with contextlib.suppress(FileNotFoundError):
                (out / name).unlink()
    write_text_atomic(out / "config.toml", config_to_toml(cfg))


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
    found = [name for name in RUN_MARKERS if (out / name).exists()]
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


def check_resume(ck: dict, cfg: TwinConfig, seed: int, backend_name: str, path: Path) -> None:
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
               else tuple(k for k in METRICS_HEADER if k not in NEW_METRICS))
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


def run_json(seed: int, backend_name: str, episodes: int, started: float | None = None) -> str:
    return json.dumps({
        "seed": seed, "backend": backend_name, "episodes": episodes,
        "started_unix": time.time() if started is None else started,
        "python": platform.python_version(), "torch": torch.__version__,
        "numpy": np.__version__, "mujoco": __import__("mujoco").__version__,
        "machine": platform.machine(),
    }, indent=2)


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
