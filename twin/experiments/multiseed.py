"""``twin train --seeds``: one training run per seed, in parallel on Ray.

``DIR/seed_<n>/`` is an ordinary run directory (as ``twin train --seed n --out
DIR/seed_<n>`` makes it: config, run.json, metrics.csv, checkpoint, policy,
curves), so each seed resumes, evaluates and renders like any other run.
``DIR/summary.csv`` has one row per seed (its last episode and the mean score of
its last tenth of episodes) and, under them, their mean and sample standard
deviation.

The calibrated tables a run needs are built here first, once, so that the
workers load them instead of each sweeping the physics.
"""

from __future__ import annotations

import csv
import io
import statistics
from pathlib import Path

from twin.config import TwinConfig, config_from_dict, config_to_dict
from twin.errors import TwinError
from twin.io import check_output_dir, output_folder, write_text_atomic
from twin.progress import bar

__all__ = ["train_seeds", "SUMMARY_FILE", "SUMMARY_HEADER", "seed_dir", "seed_runs"]

SUMMARY_FILE = "summary.csv"
SUMMARY_HEADER = ("seed", "episodes", "score", "products", "robot_idle_s", "human_idle_s",
                  "score_last_tenth", "steps", "wall_s")
"""Columns of ``summary.csv``: the seed; episodes done; the last episode's score,
products and idle [s]; the mean score of the last tenth of the episodes; the
environment steps and wall time [s] of this call's training."""


def seed_dir(out: Path, seed: int) -> Path:
    """The run directory of ``seed`` under a multi-seed ``out``."""
    return Path(out) / f"seed_{seed}"


def seed_runs(out: Path) -> list[tuple[int, Path]]:
    """The finished runs of a multi-seed ``out``: ``[(seed, DIR/seed_<n>)]`` of the subfolders
    named ``seed_<n>`` that hold a policy (``policy.json``), by seed (the rows that
    ``twin leaderboard --replicate`` reports across training runs)."""
    from twin.dqn.checkpoint import POLICY_MANIFEST

    found = []
    for path in Path(out).glob("seed_*"):
        tail = path.name.removeprefix("seed_")
        if tail.isdigit() and str(int(tail)) == tail and (path / POLICY_MANIFEST).is_file():
            found.append((int(tail), path))
    return sorted(found)


def _train_one(job: tuple) -> tuple[list[dict], int, float]:
    from twin.experiments.train import train

    data, out, backend_name, seed, episodes, resume, force = job
    result = train(config_from_dict(data, "<train --seeds>"), Path(out), backend_name=backend_name, seed=seed,
                   resume=resume, episodes=episodes, progress=False, force=force)
    return result.rows, result.steps, result.wall_s


def train_seeds(cfg: TwinConfig, out: Path, seeds: list[int], backend_name: str = "calibrated",
                episodes: int | None = None, resume: bool = False, force: bool = False,
                progress: bool = True, message=None, serial: bool = False) -> Path:
    """Train one run per seed into ``out/seed_<n>`` on Ray; returns the summary's path.

    ``message(text)`` announces a physics sweep for a table that is not yet
    built. Every run directory is checked (as :func:`twin.experiments.train.train` checks
    it) before any training starts, so a clash is reported at once, not after
    the other seeds trained. ``serial`` trains the seeds one after another in this process
    (one core), not on Ray.
    """
    from twin.errors import check_count, check_seed
    from twin.experiments.runs import check_run_dir, check_run_options
    from twin.experiments.train import check_learner

    if not seeds:
        raise TwinError("--seeds is empty; give seeds such as 0,1,2,3,4")
    seeds = [check_seed(s) for s in seeds]
    if len(set(seeds)) != len(seeds):
        raise TwinError(f"--seeds repeats a seed ({','.join(map(str, seeds))}); give each seed once")
    if episodes is not None:
        episodes = check_count(episodes, "--episodes")
    check_run_options(backend_name, resume, force)
    check_learner(cfg)
    out = Path(out)
    if (out / SUMMARY_FILE).exists() and not (resume or force):
        raise TwinError(f"--out {out} already holds a multi-seed run ({SUMMARY_FILE}); pass --resume to continue "
                        "it, --force to replace it, or choose another --out")
    for seed in seeds:
        run = seed_dir(out, seed)
        if run.exists():
            check_output_dir(run, "--out", create=False)
        if run.exists() or resume:
            check_run_dir(run, resume=resume, force=force)
    with output_folder(out, "--out", (), what="a multi-seed run", holder="another twin train --seeds") as out:
        return _train_seeds_into(cfg, out, seeds, backend_name, episodes, resume, force, progress, message, serial)


def _train_seeds_into(cfg: TwinConfig, out: Path, seeds: list[int], backend_name: str, episodes: int | None,
                      resume: bool, force: bool, progress: bool, message, serial: bool = False) -> Path:
    from twin.parallel import map_jobs
    from twin.robot.backends import make_backend

    make_backend(backend_name, cfg, progress=message)  # sweeps any table the runs need, once, here
    data = config_to_dict(cfg)
    jobs = [(data, str(seed_dir(out, s)), backend_name, s, episodes, resume, force) for s in seeds]
    rows = []
    with bar(len(jobs), "seeds", "run", progress) as b:
        for k, (metrics, steps, wall_s) in enumerate(map_jobs(_train_one, jobs, serial=serial)):
            rows.append(_summary_row(seeds[k], metrics, steps, wall_s))
            b.update(1)
    path = out / SUMMARY_FILE
    write_text_atomic(path, _summary_csv(rows))
    return path


def _summary_row(seed: int, metrics: list[dict], steps: int, wall_s: float) -> dict:
    last = metrics[-1]
    tail = metrics[-max(1, len(metrics) // 10):]
    return {"seed": seed, "episodes": len(metrics), "score": last["score"], "products": last["products"],
            "robot_idle_s": last["robot_idle_s"], "human_idle_s": last["human_idle_s"],
            "score_last_tenth": statistics.fmean(r["score"] for r in tail), "steps": steps, "wall_s": wall_s}


def _summary_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(SUMMARY_HEADER)
    for r in rows:
        w.writerow([r[k] for k in SUMMARY_HEADER])
    numeric = SUMMARY_HEADER[1:]
    w.writerow(["mean", *(statistics.fmean(r[k] for r in rows) for k in numeric)])
    w.writerow(["std", *((statistics.stdev(r[k] for r in rows) if len(rows) > 1 else 0.0) for k in numeric)])
    return buf.getvalue()
