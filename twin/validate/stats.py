"""The statistics of a validation: summaries, bias, MAPE and the Kolmogorov-Smirnov distance.

Pure functions of arrays of real and twin values; no twin, no log format.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ks_distance", "summary", "station_stats"]

_TIE_RTOL, _TIE_ATOL = 1e-6, 1e-5
"""Values this close (relative, absolute [s]) to their pooled neighbour tie in :func:`ks_distance`."""


def ks_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov statistic: max |F_a - F_b| over the pooled values.

    Values within 1e-5 s + 1e-6 x |value| of their pooled neighbour tie (a log's
    resolution is a millisecond at best, its numbers' formatting noise far
    below), so the distance does not depend on which side of a rounding
    boundary a value falls and ks(a, b) == ks(b, a)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    pooled = np.concatenate([a, b])
    order = np.argsort(pooled, kind="stable")
    s = pooled[order]
    from_a = (order < len(a)).astype(np.int64)
    # Each run of tied values ends where the next value is clearly larger.
    ends = np.append(np.flatnonzero(np.diff(s) > _TIE_ATOL + _TIE_RTOL * np.abs(s[1:])), len(s) - 1)
    ca = np.cumsum(from_a)[ends]
    cb = (ends + 1) - ca
    return float(np.max(np.abs(ca / len(a) - cb / len(b))))


def summary(x: np.ndarray, unit: str = "s") -> dict:
    return {f"mean_{unit}": float(np.mean(x)), f"median_{unit}": float(np.median(x)),
            f"p5_{unit}": float(np.percentile(x, 5)), f"p95_{unit}": float(np.percentile(x, 95))}


def station_stats(real: np.ndarray, twin: np.ndarray, paired: bool, tolerance: float, unit: str = "s") -> dict:
    """The comparison of one station's ``real`` and ``twin`` values, keys suffixed with ``unit``
    ("s": cycle times; "wh": energies). For energies the paired MAPE skips readings of 0
    (``mape_n``: over how many rows it ran; None when it ran over none)."""
    r, t = summary(real, unit), summary(twin, unit)
    u = f"_{unit}"
    bias = (t["mean" + u] - r["mean" + u]) / r["mean" + u] * 100.0
    extra = {}
    if paired and unit == "s":
        mape = float(np.mean(np.abs(twin - real) / real) * 100.0)
    elif paired:
        nonzero = real > 0
        extra["mape_n"] = int(nonzero.sum())
        mape = float(np.mean(np.abs(twin[nonzero] - real[nonzero]) / real[nonzero]) * 100.0) if nonzero.any() \
            else None  # every reading 0: no relative error
    else:
        q = np.linspace(0.5, 99.5, 100)
        qr, qt = np.percentile(real, q), np.percentile(twin, q)
        mape = float(np.mean(np.abs(qt - qr) / qr) * 100.0)
    return {
        "n": int(len(real)), "n_twin": int(len(twin)),
        "real_mean" + u: r["mean" + u], "twin_mean" + u: t["mean" + u],
        "real_median" + u: r["median" + u], "twin_median" + u: t["median" + u],
        "real_p5" + u: r["p5" + u], "twin_p5" + u: t["p5" + u], "real_p95" + u: r["p95" + u],
        "twin_p95" + u: t["p95" + u],
        "bias_pct": bias, "mape_pct": mape, **extra, "ks": ks_distance(real, twin),
        "pass": bool(abs(bias) <= tolerance * 100.0),
    }
