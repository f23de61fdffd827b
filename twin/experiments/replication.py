"""Replication across training runs, as rliable reports it (Agarwal et al. 2021, "Deep Reinforcement
Learning at the Edge of the Statistical Precipice", NeurIPS): the interquartile mean of the runs'
scores, its stratified-bootstrap 95% interval, and the probability of improvement over a rival.

Written here in numpy (no rliable dependency), to the paper's definitions:

* **Scores** are a matrix ``(runs, tasks)``: one row per training run (a training seed), one column
  per task. In the twin a task is one held-out evaluation seed of one scenario (``twin evaluate
  --seeds``' seed k: its stoppages and its operator), and a score is the normalised cost per good
  product of that run on that seed (0 = ``static``, 100 = the break-aware planner,
  :func:`twin.experiments.evaluate.normalised_score`). Every run and the rival meet the same draws on
  a task (common random numbers), so a column compares like with like.
* **IQM** (:func:`iqm`): the mean of the middle 50% of all ``runs x tasks`` scores, as rliable's
  ``metrics.aggregate_iqm`` = ``scipy.stats.trim_mean(scores, 0.25, axis=None)``: sort, drop
  ``floor(0.25 n)`` from each end, average the rest.
* **Stratified bootstrap** (:func:`stratified_bootstrap`): each replicate redraws, task by task, that
  task's runs with replacement (rliable's ``StratifiedBootstrap``: the tasks are strata, never
  resampled); the interval is the percentile interval of the statistic over the replicates
  (rliable's default ``method="percentile"``), ``reps`` replicates.
* **Probability of improvement** (:func:`probability_of_improvement`): ``P(X > Y)`` averaged over
  tasks, where per task it is the Mann-Whitney U statistic over ``n_x n_y``: the share of (run of X,
  run of Y) pairs in which X's score is higher, a tie counting a half (rliable's
  ``metrics.probability_of_improvement``). Its interval redraws X's and Y's runs independently
  within each task (rliable's ``StratifiedIndependentBootstrap``). A rival with one run (a tuned
  controller: deterministic given the task) is a Y of one run per task.

Randomness comes in as a :class:`numpy.random.Generator`, never from a global state.
"""

from __future__ import annotations

import csv
import io
import math

import numpy as np

from twin.errors import TwinError

__all__ = ["iqm", "stratified_bootstrap", "probability_of_improvement", "poi_interval", "summarise",
           "REPS", "CONFIDENCE", "SCORES_HEADER", "scores_csv"]

REPS = 10_000
"""Bootstrap replicates by default (rliable's examples use 2,000 to 50,000; with 5 runs x 5 tasks
the percentile interval's ends move by under 0.1 score points between 10,000-replicate draws)."""
CONFIDENCE = 0.95
"""The interval's coverage."""


def _matrix(scores, name: str) -> np.ndarray:
    """``scores`` as a finite float64 ``(runs, tasks)`` array with at least one run and one task."""
    a = np.asarray(scores, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise TwinError(f"{name} must be a (runs, tasks) matrix with at least one of each, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise TwinError(f"{name} holds a value that is not a finite number (a run with no good product?)")
    return a


def iqm(scores) -> float:
    """The interquartile mean of all the scores (any shape): sorted, ``floor(n / 4)`` dropped at each
    end, the rest averaged (``scipy.stats.trim_mean(x, 0.25, axis=None)``)."""
    x = np.sort(np.asarray(scores, dtype=np.float64).ravel())
    if x.size == 0:
        raise TwinError("iqm of no scores")
    cut = int(0.25 * x.size)
    return float(x[cut:x.size - cut].mean())


def _iqm_rows(samples: np.ndarray) -> np.ndarray:
    """IQM of each replicate: ``samples`` ``(reps, n)`` -> ``(reps,)``."""
    n = samples.shape[1]
    cut = int(0.25 * n)
    return np.sort(samples, axis=1)[:, cut:n - cut].mean(axis=1)


def _check_boot(reps: int, confidence: float) -> None:
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise TwinError(f"reps must be a whole number of at least 1, got {reps!r}")
    if isinstance(confidence, bool) or not isinstance(confidence, (int, float)) or not 0 < confidence < 1:
        raise TwinError(f"confidence must be a number above 0 and below 1, got {confidence!r}")


def _resample(a: np.ndarray, rng: np.random.Generator, reps: int) -> np.ndarray:
    """``(reps, runs, tasks)``: each task's runs redrawn with replacement, the tasks kept."""
    runs, tasks = a.shape
    idx = rng.integers(0, runs, size=(reps, runs, tasks))
    return a[idx, np.arange(tasks)[None, None, :]]


def _interval(values: np.ndarray, confidence: float) -> tuple[float, float]:
    lo, hi = np.quantile(values, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(lo), float(hi)


def stratified_bootstrap(scores, rng: np.random.Generator, statistic: str = "iqm", reps: int = REPS,
                         confidence: float = CONFIDENCE) -> dict:
    """The point estimate and percentile interval of ``statistic`` (``"iqm"`` or ``"mean"``) of
    ``scores`` ``(runs, tasks)`` under the stratified bootstrap (module docstring).

    Returns ``{"estimate", "low", "high", "runs", "tasks", "reps"}``."""
    a = _matrix(scores, "scores")
    _check_boot(reps, confidence)
    if statistic not in ("iqm", "mean"):
        raise TwinError(f"statistic must be iqm or mean, got {statistic!r}")
    boot = _resample(a, rng, reps).reshape(reps, -1)
    values = _iqm_rows(boot) if statistic == "iqm" else boot.mean(axis=1)
    estimate = iqm(a) if statistic == "iqm" else float(a.mean())
    low, high = _interval(values, confidence)
    return {"estimate": estimate, "low": low, "high": high, "runs": a.shape[0], "tasks": a.shape[1], "reps": reps}


def _poi(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """P(X > Y) of (..., n_x, tasks) and (..., n_y, tasks): ties a half, averaged over tasks."""
    gt = (x[..., :, None, :] > y[..., None, :, :]).mean(axis=(-3, -2))
    eq = (x[..., :, None, :] == y[..., None, :, :]).mean(axis=(-3, -2))
    return (gt + 0.5 * eq).mean(axis=-1)


def probability_of_improvement(x, y) -> float:
    """``P(X > Y)``: per task the share of (run of X, run of Y) pairs with X's score above Y's, a tie
    a half (the Mann-Whitney U over ``n_x n_y``), averaged over the tasks. ``x`` ``(n_x, tasks)``,
    ``y`` ``(n_y, tasks)``, the same tasks in the same order."""
    a, b = _matrix(x, "x"), _matrix(y, "y")
    if a.shape[1] != b.shape[1]:
        raise TwinError(f"x and y must score the same tasks, got {a.shape[1]} and {b.shape[1]}")
    return float(_poi(a, b))


def poi_interval(x, y, rng: np.random.Generator, reps: int = REPS, confidence: float = CONFIDENCE) -> dict:
    """:func:`probability_of_improvement` with its percentile interval, X's and Y's runs redrawn
    independently within each task. ``{"estimate", "low", "high", "reps"}``."""
    a, b = _matrix(x, "x"), _matrix(y, "y")
    estimate = probability_of_improvement(a, b)
    _check_boot(reps, confidence)
    values = np.empty(reps)
    chunk = max(1, 2_000_000 // (a.shape[0] * b.shape[0] * a.shape[1]))
    for start in range(0, reps, chunk):
        n = min(chunk, reps - start)
        values[start:start + n] = _poi(_resample(a, rng, n), _resample(b, rng, n))
    low, high = _interval(values, confidence)
    return {"estimate": estimate, "low": low, "high": high, "reps": reps}


def summarise(scores, rival, rng: np.random.Generator, reps: int = REPS, confidence: float = CONFIDENCE) -> dict:
    """A replicated row: ``scores`` ``(runs, tasks)`` of the learner, ``rival`` ``(n, tasks)`` of the
    rival on the same tasks. ``{"runs", "tasks", "iqm": stratified_bootstrap, "mean": ...,
    "run_means": [per run, over the tasks], "poi": poi_interval (learner over rival),
    "rival_iqm"}``."""
    a, b = _matrix(scores, "scores"), _matrix(rival, "rival")
    return {"runs": a.shape[0], "tasks": a.shape[1],
            "iqm": stratified_bootstrap(a, rng, "iqm", reps, confidence),
            "mean": stratified_bootstrap(a, rng, "mean", reps, confidence),
            "run_means": [float(v) for v in a.mean(axis=1)],
            "poi": poi_interval(a, b, rng, reps, confidence), "rival_iqm": iqm(b)}


SCORES_HEADER = ("row", "training_seed", "eval_seed", "score", "cost_per_good_product", "good_products", "oee",
                 "rival_cost_per_good_product", "rival_good_products", "paired_cost", "paired_good_products",
                 "policy_sha256")
"""Columns of the per-run CSV (one line per training run and held-out seed): the row's label, the
run's training seed, the held-out evaluation seed, the normalised score, the cost per good product
[EUR], good products and OEE (a fraction), the rival's cost and good products on the same seed, the
paired differences (run - rival), and the run's policy files' digest."""


def scores_csv(lines: list[dict]) -> str:
    """The per-run CSV (:data:`SCORES_HEADER`) of ``lines`` (dicts with those keys)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SCORES_HEADER)
    for line in lines:
        w.writerow(["" if line[k] is None or (isinstance(line[k], float) and math.isnan(line[k])) else line[k]
                    for k in SCORES_HEADER])
    return buf.getvalue()
