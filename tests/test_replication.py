"""rliable's statistics (Agarwal et al. 2021) in numpy: the interquartile mean, the stratified
bootstrap's percentile interval, the probability of improvement; against hand-computed cases,
SciPy's trim_mean and Mann-Whitney U, and the exact bootstrap distribution of tiny samples."""

import numpy as np
import pytest
from scipy import stats

from twin.errors import TwinError
from twin.experiments.replication import (SCORES_HEADER, iqm, poi_interval, probability_of_improvement, scores_csv,
                                          stratified_bootstrap, summarise)


def test_iqm_is_the_mean_of_the_middle_half_as_scipy_trims_it() -> None:
    assert iqm([1, 2, 3, 4]) == 2.5  # 1 dropped at each end: (2 + 3) / 2
    assert iqm([100, 1, 4, 2, 3]) == 3.0  # floor(5 / 4) = 1 dropped at each end: (2 + 3 + 4) / 3
    assert iqm([7.0]) == 7.0 and iqm([1, 9]) == 5.0  # fewer than 4: nothing dropped
    assert iqm([[1, 2], [3, 40], [5, 6], [7, -80]]) == (2 + 3 + 5 + 6) / 4  # runs x tasks, pooled
    rng = np.random.default_rng(3)
    for n in (5, 6, 7, 8, 13, 25):
        x = rng.normal(size=n)
        assert iqm(x) == pytest.approx(stats.trim_mean(x, 0.25))  # rliable's aggregate_iqm


def test_probability_of_improvement_counts_pairs_ties_a_half_averaged_over_tasks() -> None:
    assert probability_of_improvement([[1], [3]], [[2]]) == 0.5  # 1 > 2 no, 3 > 2 yes
    assert probability_of_improvement([[2]], [[2]]) == 0.5  # a tie
    # two tasks: task 0 X always wins (1), task 1 one pair of four (0.25): mean 0.625
    assert probability_of_improvement([[5, 0], [6, 3]], [[1, 2], [2, 4]]) == pytest.approx((1 + 0.25) / 2)
    rng = np.random.default_rng(5)
    x, y = rng.integers(0, 4, size=(6, 1)), rng.integers(0, 4, size=(4, 1))  # ties on purpose
    u = stats.mannwhitneyu(x[:, 0], y[:, 0], alternative="greater").statistic
    assert probability_of_improvement(x, y) == pytest.approx(u / (6 * 4))
    with pytest.raises(TwinError, match="same tasks"):
        probability_of_improvement([[1, 2]], [[1]])


def test_the_bootstrap_interval_of_two_runs_is_the_exact_distributions() -> None:
    # two runs a, b on one task: a resample's mean is a (1/4), (a + b) / 2 (1/2) or b (1/4), so
    # its 2.5% and 97.5% quantiles are a and b, and a 40% interval is the middle value's
    out = stratified_bootstrap([[1.0], [3.0]], np.random.default_rng(0), "mean", reps=4000)
    assert out["estimate"] == 2.0 and (out["low"], out["high"]) == (1.0, 3.0)
    mid = stratified_bootstrap([[1.0], [3.0]], np.random.default_rng(0), "mean", reps=4000, confidence=0.4)
    assert (mid["low"], mid["high"]) == (2.0, 2.0)
    assert out["runs"] == 2 and out["tasks"] == 1 and out["reps"] == 4000


def test_the_bootstrap_is_stratified_by_task() -> None:
    # within each task every run scores the same, so redrawing runs task by task never moves the
    # mean; a bootstrap that pooled the tasks would give means from 0 to 10
    scores = [[0.0, 10.0], [0.0, 10.0], [0.0, 10.0]]
    out = stratified_bootstrap(scores, np.random.default_rng(1), "mean", reps=500)
    assert out["low"] == out["high"] == out["estimate"] == 5.0
    iq = stratified_bootstrap(scores, np.random.default_rng(1), "iqm", reps=500)
    assert iq["low"] == iq["high"] == iq["estimate"] == 5.0


def test_the_intervals_cover_the_estimate_and_repeat_with_the_seed() -> None:
    rng = np.random.default_rng(11)
    x = rng.normal(60, 10, size=(5, 5))
    a = stratified_bootstrap(x, np.random.default_rng(2), "iqm", reps=2000)
    b = stratified_bootstrap(x, np.random.default_rng(2), "iqm", reps=2000)
    assert a == b and a["low"] <= a["estimate"] <= a["high"]
    y = np.full((1, 5), 55.0)  # a deterministic rival: one run per task
    p = poi_interval(x, y, np.random.default_rng(2), reps=2000)
    assert p["estimate"] == pytest.approx(float((x > 55).mean()))
    assert 0 <= p["low"] <= p["estimate"] <= p["high"] <= 1
    s = summarise(x, y, np.random.default_rng(2), reps=500)
    assert s["runs"] == 5 and s["tasks"] == 5 and s["run_means"] == pytest.approx(list(x.mean(axis=1)))
    assert s["rival_iqm"] == 55.0 and s["poi"]["estimate"] == p["estimate"]


def test_bad_scores_are_one_line_errors() -> None:
    with pytest.raises(TwinError, match="not a finite number"):
        stratified_bootstrap([[1.0], [float("nan")]], np.random.default_rng(0))
    with pytest.raises(TwinError, match="reps must be"):
        stratified_bootstrap([[1.0]], np.random.default_rng(0), reps=0)
    with pytest.raises(TwinError, match="confidence must be"):
        stratified_bootstrap([[1.0]], np.random.default_rng(0), confidence=1.0)
    with pytest.raises(TwinError, match="statistic must be"):
        stratified_bootstrap([[1.0]], np.random.default_rng(0), "median")
    with pytest.raises(TwinError, match="iqm of no scores"):
        iqm([])


def test_the_scores_csv_has_its_header_and_blank_for_none() -> None:
    line = dict.fromkeys(SCORES_HEADER, 1)
    line["row"], line["oee"] = "target-dqn", None
    text = scores_csv([line])
    head, row = text.splitlines()
    assert head == ",".join(SCORES_HEADER) and row.startswith("target-dqn,1,1,1,1,1,,")
