"""The statistics of a validation: summaries, the equivalence test of the mean, the distribution check.

Pure functions of arrays of real and twin values; no twin, no log format (docs/validation.md,
"The verdict", has the formulas).

* **The mean**, by an equivalence test. The relative bias b = (mean twin - mean real) /
  mean real gets a confidence interval (default 95%) from the delta method: for paired
  rows (a cycles log: each real cycle and the twin's cycle drawn under its conditions),
  z_i = t_i - (1 + b) r_i and SE(b) = SD(z) / (mean(r) sqrt(n_eff(z))); for unpaired
  samples (a completions log's gaps), SE(b)^2 = [Var(t) / n_eff(t) + (1 + b)^2 Var(r) /
  n_eff(r)] / mean(r)^2, with Welch-Satterthwaite degrees of freedom. Consecutive cycles
  are correlated (fatigue, a slowly moving speed factor), so each variance of a mean uses
  the effective sample size n_eff = n / tau, tau = 1 + 2 sum_k rho_k the integrated
  autocorrelation time, truncated by Geyer's initial monotone positive sequence
  (:func:`effective_n`; never above n). The interval is b +- t(1 - alpha / 2, df) x SE.
  PASS when it lies inside +- the tolerance (two one-sided tests, each at alpha / 2),
  FAIL when it lies wholly outside (above +tol or below -tol), INCONCLUSIVE otherwise,
  with the cycles that would settle it (:func:`cycles_to_settle`).
* **The distribution**, beside the mean: the two-sample Kolmogorov-Smirnov distance with its
  p-value (:func:`ks_pvalue`, effective sizes in place of n: for paired rows the paired
  differences' n_eff, since both samples share the rows' conditions and differ by the rows' own
  noise; for unpaired samples each one's own) and the
  Wasserstein-1 distance (the mean distance a cycle moves to turn one distribution into the
  other; :func:`wasserstein1`) relative to the real mean, both raw and with the means
  matched first (the shape alone, the mean being the equivalence test's). The shape differs
  when p < :data:`SHAPE_ALPHA` and the shape's W1 exceeds the shape threshold (default the
  tolerance): a difference that is both real and as large as the one the mean may not make.

Student's t quantiles and the Kolmogorov distribution are computed here (numpy and math
only; tests check them against published tables).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ks_distance", "ks_pvalue", "summary", "station_stats", "effective_n", "t_quantile", "wasserstein1",
           "mean_interval", "cycles_to_settle", "CONFIDENCE", "SHAPE_ALPHA", "HAIR_REL", "MAX_SETTLE_CYCLES"]

PIECE = 1 << 20
"""Values :func:`ks_distance`, :func:`wasserstein1` and :func:`effective_n` work on at a time
(their temporaries a few times 8 MB, at any number of cycles)."""
_TIE_RTOL, _TIE_ATOL = 1e-6, 1e-5
"""Values this close (relative, absolute [s]) to their pooled neighbour tie in :func:`ks_distance`."""
CONFIDENCE = 0.95
"""The default confidence of the bias's interval (two one-sided tests, each at 2.5%)."""
SHAPE_ALPHA = 0.05
"""The Kolmogorov-Smirnov p-value below which a difference of the distributions counts as real."""
HAIR_REL = 0.02
"""|bias| within this share of the tolerance of it (0.1 point at 5%): no amount of data settles the
verdict in practice, and the report says so rather than name a number of cycles."""
MAX_SETTLE_CYCLES = 10_000_000
"""Beyond this many cycles (years of a line) "more data" is no answer either."""
_MIN_ACF_N = 4
"""Fewer values than this: no autocorrelation is estimated (n_eff = n)."""
_ACF_BLOCK = 1 << 16
"""The first block of lags :func:`effective_n` tries on a series of more than :data:`PIECE` values."""


def ks_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov statistic: max |F_a - F_b| over the pooled values.

    Values within 1e-5 s + 1e-6 x |value| of their pooled neighbour tie (a log's
    resolution is a millisecond at best, its numbers' formatting noise far
    below), so the distance does not depend on which side of a rounding
    boundary a value falls and ks(a, b) == ks(b, a).

    The pooled values are walked :data:`PIECE` at a time, each run of ties closed where the next
    value is clearly larger and the two sides counted there by bisection, so that the temporaries
    stay a few MB at any size (the same integers and divisions as a cumulative count: exact)."""
    a, b = np.sort(np.asarray(a, float)), np.sort(np.asarray(b, float))
    s = np.concatenate([a, b])
    s.sort()
    n = len(s)
    best = 0.0
    for lo in range(0, n, PIECE):
        hi = min(lo + PIECE, n)  # the values s[lo:hi]; a run ends at i where s[i + 1] is clearly larger, or at n - 1
        nxt = s[lo + 1:hi + 1]
        here = s[lo:lo + len(nxt)]
        ends = np.flatnonzero(nxt - here > _TIE_ATOL + _TIE_RTOL * np.abs(nxt)) + lo
        if hi == n:
            ends = np.append(ends, n - 1)
        if not ends.size:
            continue
        ca = np.searchsorted(a, s[ends], side="right")  # the a values at or below the run's end
        cb = (ends + 1) - ca
        best = max(best, float(np.max(np.abs(ca / len(a) - cb / len(b)))))
    return best


def kolmogorov_q(lam: float) -> float:
    """P(K > lam) of the Kolmogorov distribution: 2 sum_k (-1)^(k-1) exp(-2 k^2 lam^2)."""
    if lam < 0.2:
        return 1.0
    total = 0.0
    for k in range(1, 101):
        term = 2.0 * (-1) ** (k - 1) * math.exp(-2.0 * k * k * lam * lam)
        total += term
        if abs(term) < 1e-16:
            break
    return float(min(max(total, 0.0), 1.0))


def ks_pvalue(d: float, n: float, m: float) -> float:
    """The two-sample KS test's p-value of distance ``d`` between samples of (effective) sizes
    ``n`` and ``m``: the Kolmogorov distribution at (sqrt(N) + 0.12 + 0.11 / sqrt(N)) d,
    N = n m / (n + m) (Stephens' small-sample correction; Press et al., Numerical Recipes,
    14.3). 1 where either size is below 1."""
    if not (n >= 1 and m >= 1) or not math.isfinite(d):
        return 1.0
    ne = n * m / (n + m)
    s = math.sqrt(ne)
    return kolmogorov_q((s + 0.12 + 0.11 / s) * d)


def wasserstein1(a: np.ndarray, b: np.ndarray, shift: tuple[float, float] | None = None) -> float:
    """Wasserstein-1 distance of two samples' empirical distributions: the integral of
    |F_a(x) - F_b(x)| dx, in the values' unit (the mean distance a value moves). ``shift``:
    (da, db) taken off each side's values first (their means: the shapes alone), on the sorted
    copies (the same values as sorting a - da, without a shifted copy of each side).

    Summed :data:`PIECE` pooled values at a time (bounded temporaries at any size): one piece,
    so the plain sum, up to :data:`PIECE` values; beyond, the pieces' sums added, which rounds
    differently in the last bits (1e-12 relative at most)."""
    a, b = np.sort(np.asarray(a, float)), np.sort(np.asarray(b, float))
    if shift is not None:  # x - d keeps the order, so the shifted sorted values are the sorted shifted ones
        a -= shift[0]
        b -= shift[1]
    pooled = np.concatenate([a, b])
    pooled.sort()
    total = []
    for lo in range(0, len(pooled) - 1, PIECE):
        x = pooled[lo:lo + PIECE + 1]  # x[:-1] the piece's values, x[1:] the next ones
        widths = np.diff(x)
        fa = np.searchsorted(a, x[:-1], side="right") / len(a)
        fb = np.searchsorted(b, x[:-1], side="right") / len(b)
        total.append(np.sum(np.abs(fa - fb) * widths))
    if not total:  # one value in all: nothing to move
        return 0.0
    return float(total[0]) if len(total) == 1 else float(sum(total))


def _autocorr(x: np.ndarray) -> np.ndarray:
    """The sample autocorrelation rho_k, k = 0 .. n - 1 (the biased estimator, divided by n), by FFT."""
    x = np.asarray(x, float) - np.mean(x)
    n = len(x)
    size = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(x, size)
    acov = np.fft.irfft(f * np.conjugate(f), size)[:n] / n
    return acov / acov[0]


def _autocorr_lags(x: np.ndarray, lags: int) -> np.ndarray:
    """rho_k for k = 0 .. ``lags`` - 1 (as :func:`_autocorr`, the same estimator) of a long series,
    block by block: each block of ``lags`` values against itself and the next block, by FFTs of
    2 x ``lags`` points, so that memory stays a few blocks at any n (the same sums, added in
    another order: equal to :func:`_autocorr`'s to rounding, 1e-12)."""
    x = np.asarray(x, float) - np.mean(x)
    n, size = len(x), 2 * lags
    acov = np.zeros(lags)
    for lo in range(0, n, lags):
        u = np.fft.rfft(x[lo:lo + lags], size)
        v = np.fft.rfft(x[lo:lo + size], size)
        acov += np.fft.irfft(np.conjugate(u) * v, size)[:lags]
    return acov / acov[0]


def _geyer_gamma(rho: np.ndarray) -> tuple[np.ndarray, bool]:
    """(Gamma_m = rho_2m + rho_2m+1 while positive, made non-increasing; whether a non-positive
    pair ended it within ``rho``)."""
    pairs = len(rho) // 2
    gamma = rho[0:2 * pairs:2] + rho[1:2 * pairs:2]
    stop = np.flatnonzero(gamma <= 0)
    gamma = gamma[:stop[0]] if stop.size else gamma
    return np.minimum.accumulate(gamma) if gamma.size else gamma, bool(stop.size)


def effective_n(x: np.ndarray) -> float:
    """The effective sample size of the mean of a series ``x`` (in time order): n / tau,
    tau = -1 + 2 sum_m Gamma_m, Gamma_m = rho_2m + rho_2m+1 summed while positive and made
    non-increasing (Geyer 1992, the initial monotone sequence estimator). Never above n (a
    negatively correlated series is not counted as more data than it has); n for fewer than
    4 values or a constant series.

    Up to :data:`PIECE` values the autocorrelation comes from one FFT of the whole series; a
    longer one's (a cycles log of millions of rows) from :func:`_autocorr_lags`, its lags in
    blocks of 2^16 and up until a non-positive pair ends the sum (one FFT of 2^24 points for 5
    million cycles would take 0.4 GB), which equals the one FFT's to rounding."""
    x = np.asarray(x, float)
    n = len(x)
    if n < _MIN_ACF_N or not np.ptp(x) > 0:
        return float(n)
    if n <= PIECE:
        gamma, _ = _geyer_gamma(_autocorr(x))
    else:
        lags = _ACF_BLOCK
        while True:
            gamma, ended = _geyer_gamma(_autocorr_lags(x, lags)[:n])
            if ended or lags >= n:
                break
            lags *= 4
    if not gamma.size:
        return float(n)
    tau = -1.0 + 2.0 * float(np.sum(gamma))
    return float(n / max(tau, 1.0))


def _betacf(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz; Numerical Recipes 6.4)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, 300):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = 1.0 / (d if abs(d) > tiny else tiny)
        c = 1.0 + aa / c if abs(1.0 + aa / c) > tiny else tiny
        de = d * c
        h *= de
        if abs(de - 1.0) < 3e-16:
            break
    return h


def _betainc(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function I_x(a, b)."""
    if x <= 0.0:
        return 0.0
    if x >= 1.0:
        return 1.0
    front = math.exp(math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x) + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return front * _betacf(a, b, x) / a
    return 1.0 - front * _betacf(b, a, 1.0 - x) / b


def t_cdf(t: float, df: float) -> float:
    """Student's t distribution function with ``df`` (> 0, any real) degrees of freedom."""
    tail = 0.5 * _betainc(0.5 * df, 0.5, df / (df + t * t))
    return 1.0 - tail if t >= 0 else tail


def t_quantile(p: float, df: float) -> float:
    """Student's t quantile: t with t_cdf(t, df) = p (0 < p < 1; df > 0; the normal's for
    df = inf), by bisection to 1e-12."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"a quantile needs 0 < p < 1, got {p}")
    if math.isinf(df):
        return _normal_quantile(p)
    if p < 0.5:
        return -t_quantile(1.0 - p, df)
    lo, hi = 0.0, 1.0
    while t_cdf(hi, df) < p:
        hi *= 2.0
        if hi > 1e12:
            return math.inf
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if t_cdf(mid, df) < p:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def _normal_quantile(p: float) -> float:
    """The standard normal quantile, by bisection on erf (to 1e-12)."""
    lo, hi = -40.0, 40.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * (1.0 + math.erf(mid / math.sqrt(2.0))) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def mean_interval(real: np.ndarray, twin: np.ndarray, paired: bool, confidence: float = CONFIDENCE) -> dict:
    """The relative bias b = mean(twin) / mean(real) - 1 and its ``confidence`` interval (module
    docstring). ``real`` and ``twin`` in time order. Returns ``bias``, ``lo``, ``hi``, ``se``
    (fractions; NaN with fewer than 2 values a side), ``df``, ``n_eff`` (of the real side, or of
    the paired differences) and ``n_eff_twin``, ``t`` (the quantile used) and ``inflation`` =
    n / n_eff (how many logged cycles one independent cycle is worth)."""
    r, t = np.asarray(real, float), np.asarray(twin, float)
    mr, mt = float(np.mean(r)), float(np.mean(t))
    b = mt / mr - 1.0 if mr > 0 else math.nan  # a mean of 0 (energy readings all 0): no relative bias
    out = {"bias": b, "lo": math.nan, "hi": math.nan, "se": math.nan, "df": math.nan,
           "n_eff": float(len(r)), "n_eff_twin": float(len(t)), "t": math.nan, "inflation": 1.0}
    if len(r) < 2 or len(t) < 2 or not math.isfinite(b):
        return out
    if paired:
        z = t - (1.0 + b) * r
        ne = effective_n(z)
        se = float(np.std(z, ddof=1)) / (mr * math.sqrt(ne))
        df = max(ne - 1.0, 1.0)
        out.update(n_eff=ne, n_eff_twin=ne, inflation=len(r) / ne)
    else:
        ne_r, ne_t = effective_n(r), effective_n(t)
        vt = float(np.var(t, ddof=1)) / ne_t
        vr = (1.0 + b) ** 2 * float(np.var(r, ddof=1)) / ne_r
        se = math.sqrt(vt + vr) / mr
        denom = (vt * vt / max(ne_t - 1.0, 1.0) + vr * vr / max(ne_r - 1.0, 1.0))
        df = max((vt + vr) ** 2 / denom, 1.0) if denom > 0 else max(min(ne_r, ne_t) - 1.0, 1.0)
        out.update(n_eff=ne_r, n_eff_twin=ne_t, inflation=len(r) / ne_r)
    q = t_quantile(0.5 + confidence / 2.0, df)
    out.update(lo=b - q * se, hi=b + q * se, se=se, df=df, t=q)
    return out


BIN_CYCLES = 10
"""Unpaired samples with times: bins of this many median cycles (:func:`binned_interval`) ..."""
MIN_BINS = 8
"""... of which at least this many must hold values of both sides, else the unpaired formula."""


def binned_interval(real: np.ndarray, real_t: np.ndarray, twin: np.ndarray, twin_t: np.ndarray,
                    confidence: float = CONFIDENCE) -> dict | None:
    """The bias's interval for unpaired samples that carry times [s] (a completions log's gaps
    and the twin's over the same span, on one clock): both are binned in windows of
    :data:`BIN_CYCLES` median real cycles, and the bins that hold both sides are paired, z_k =
    mean twin_k - (1 + b') mean real_k (b' from the bin means), so that what the real line and
    the twin share at a time of the shift (fatigue, a shift's modifier) cancels as it does for
    paired rows; SE(b) = SD(z) / (mean(real_k) sqrt(n_eff(z))), df = n_eff - 1. Centred on the
    samples' own bias. None where fewer than :data:`MIN_BINS` bins hold both sides."""
    r, t = np.asarray(real, float), np.asarray(twin, float)
    rt, tt = np.asarray(real_t, float), np.asarray(twin_t, float)
    if len(r) < 2 or len(t) < 2:
        return None
    width = BIN_CYCLES * float(np.median(r))
    if not width > 0:
        return None
    t0 = min(float(rt.min()), float(tt.min()))
    kr, kt = np.floor((rt - t0) / width).astype(np.int64), np.floor((tt - t0) / width).astype(np.int64)
    size = int(max(kr.max(), kt.max())) + 1
    nr, nt = np.bincount(kr, minlength=size), np.bincount(kt, minlength=size)
    both = (nr > 0) & (nt > 0)
    if int(both.sum()) < MIN_BINS:
        return None
    mr = np.bincount(kr, r, minlength=size)[both] / nr[both]
    mt = np.bincount(kt, t, minlength=size)[both] / nt[both]
    b_bins = float(np.mean(mt) / np.mean(mr) - 1.0)
    z = mt - (1.0 + b_bins) * mr
    ne = effective_n(z)
    se = float(np.std(z, ddof=1)) / (float(np.mean(mr)) * math.sqrt(ne))
    df = max(ne - 1.0, 1.0)
    q = t_quantile(0.5 + confidence / 2.0, df)
    b = float(np.mean(t) / np.mean(r) - 1.0)
    # A bin of k cycles carries about k cycles' worth: the cycles' n_eff is the bins' scaled by their size.
    per_bin = len(r) / int(both.sum())
    return {"bias": b, "lo": b - q * se, "hi": b + q * se, "se": se, "df": df, "n_eff": min(ne * per_bin, len(r)),
            "n_eff_twin": min(ne * len(t) / int(both.sum()), len(t)), "t": q,
            "inflation": len(r) / min(ne * per_bin, len(r)), "bins": int(both.sum())}


def mean_verdict(lo: float, hi: float, tolerance: float) -> str:
    """PASS: the interval [lo, hi] lies inside [-tolerance, +tolerance]; FAIL: it lies wholly
    above +tolerance or wholly below -tolerance; INCONCLUSIVE otherwise (or undefined)."""
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return "INCONCLUSIVE"
    if -tolerance <= lo and hi <= tolerance:
        return "PASS"
    if lo > tolerance or hi < -tolerance:
        return "FAIL"
    return "INCONCLUSIVE"


def cycles_to_settle(interval: dict, n: int, tolerance: float, confidence: float = CONFIDENCE) -> dict:
    """How many cycles in all would settle an INCONCLUSIVE mean, if the bias and the spread
    stay what this log shows: the interval's half-width h(n) = t x SE must fit between |b| and
    the tolerance, ``margin`` = | tolerance - |b| |; with SE = s / sqrt(n_eff) and n_eff = n /
    inflation, n = inflation x (t s / margin)^2 (t for the new degrees of freedom, iterated).
    ``cycles`` None (and ``why`` a sentence) where no number of cycles settles it: |b| within
    :data:`HAIR_REL` x tolerance of the tolerance, or more than :data:`MAX_SETTLE_CYCLES`, or
    no spread estimated yet (fewer than 2 cycles)."""
    b, se = abs(interval["bias"]), interval["se"]
    if not math.isfinite(b):
        return {"cycles": None, "toward": None, "why": "the real mean is 0: no relative bias to judge"}
    margin = abs(tolerance - b)
    toward = "PASS" if b < tolerance else "FAIL"
    if not math.isfinite(se):
        return {"cycles": None, "toward": None,
                "why": (f"{'one cycle gives' if n == 1 else f'{n} cycles give'} no spread to judge the mean by; "
                        "log at least 10")}
    if margin < HAIR_REL * tolerance:
        return {"cycles": None, "toward": None,
                "why": (f"more data cannot settle it: the bias, {b * 100:.2f}%, is within a hair "
                        f"({HAIR_REL * tolerance * 100:.2f} point) of the tolerance {tolerance * 100:.1f}%")}
    ne = n / interval["inflation"]
    s = se * math.sqrt(ne)  # the relative SD of one independent cycle
    need = ne
    for _ in range(50):
        q = t_quantile(0.5 + confidence / 2.0, max(need - 1.0, 1.0))
        new = (q * s / margin) ** 2
        if abs(new - need) < 0.5:
            need = new
            break
        need = new
    cycles = int(math.ceil(need * interval["inflation"]))
    cycles = max(cycles, n + 1)
    if cycles > MAX_SETTLE_CYCLES:
        return {"cycles": None, "toward": toward,
                "why": (f"more data cannot settle it in practice: it would take about {cycles:,} cycles "
                        f"(the bias {b * 100:.2f}% is {margin * 100:.2f} point from the tolerance)")}
    return {"cycles": cycles, "toward": toward,
            "why": (f"about {cycles:,} cycles in all ({cycles - n:,} more) would settle it toward {toward}, "
                    "if the bias and the spread stay as this log shows them")}


def summary(x: np.ndarray, unit: str = "s") -> dict:
    return {f"mean_{unit}": float(np.mean(x)), f"median_{unit}": float(np.median(x)),
            f"p5_{unit}": float(np.percentile(x, 5)), f"p95_{unit}": float(np.percentile(x, 95))}


def _finite(x: float):
    """x, or None where it is NaN or infinite (for JSON)."""
    return float(x) if math.isfinite(x) else None


def station_stats(real: np.ndarray, twin: np.ndarray, paired: bool, tolerance: float, unit: str = "s",
                  confidence: float = CONFIDENCE, shape_tolerance: float | None = None,
                  times: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """The comparison of one station's ``real`` and ``twin`` values (each in time order), keys
    suffixed with ``unit`` ("s": cycle times; "wh": energies). For energies the paired MAPE
    skips readings of 0 (``mape_n``: over how many rows it ran; None when it ran over none).

    The verdict (module docstring): ``mean_verdict`` PASS / FAIL / INCONCLUSIVE from the
    ``confidence`` interval ``bias_ci_pct`` of ``bias_pct`` against +- ``tolerance``;
    ``shape_differs`` when the KS p-value ``ks_p`` < :data:`SHAPE_ALPHA` and the shape's
    relative W1 ``w1_shape_pct`` > ``shape_tolerance`` (default ``tolerance``); ``verdict``
    the two in words ("PASS", "PASS (mean) / SHAPE DIFFERS", ...), ``pass`` True only for a
    PASS with the same shape; ``settle``: what would settle an INCONCLUSIVE mean. ``times``:
    unpaired samples' times on one clock [s] (real, twin), for :func:`binned_interval`
    (``interval_method`` says which: ``paired``, ``binned`` or ``unpaired``)."""
    real, twin = np.asarray(real, float), np.asarray(twin, float)
    r, t = summary(real, unit), summary(twin, unit)
    u = f"_{unit}"
    bias = (t["mean" + u] - r["mean" + u]) / r["mean" + u] * 100.0 if r["mean" + u] > 0 else math.nan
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
    ci, method = None, "paired" if paired else "unpaired"
    if not paired and times is not None:
        ci = binned_interval(real, times[0], twin, times[1], confidence)
        method = "binned" if ci is not None else method
    if ci is None:
        ci = mean_interval(real, twin, paired, confidence)
    mean_v = mean_verdict(ci["lo"], ci["hi"], tolerance)
    settle = cycles_to_settle(ci, len(real), tolerance, confidence) if mean_v == "INCONCLUSIVE" else None
    ks = ks_distance(real, twin)
    # Paired rows share their conditions (the speed factor, fatigue), which the twin replays, so the
    # two empirical distributions differ by the rows' own noise: the paired differences' n_eff. Unpaired
    # samples: each its own.
    ne_r, ne_t = ((ci["n_eff"], ci["n_eff"]) if paired else (ci["n_eff"], ci["n_eff_twin"]) if method == "binned"
                  else (effective_n(real), effective_n(twin)))
    p = ks_pvalue(ks, ne_r, ne_t)
    mr = r["mean" + u]
    w1 = wasserstein1(real, twin) / mr * 100.0 if mr > 0 else math.nan
    w1_shape = (wasserstein1(real, twin, shift=(float(np.mean(real)), float(np.mean(twin)))) / mr * 100.0
                if mr > 0 else math.nan)
    shape_tol = tolerance if shape_tolerance is None else shape_tolerance
    differs = bool(p < SHAPE_ALPHA and w1_shape > shape_tol * 100.0)
    if mean_v == "PASS":
        verdict = "PASS (mean) / SHAPE DIFFERS" if differs else "PASS"
    else:
        verdict = mean_v + (" / SHAPE DIFFERS" if differs else "")
    return {
        "n": int(len(real)), "n_twin": int(len(twin)),
        "real_mean" + u: r["mean" + u], "twin_mean" + u: t["mean" + u],
        "real_median" + u: r["median" + u], "twin_median" + u: t["median" + u],
        "real_p5" + u: r["p5" + u], "twin_p5" + u: t["p5" + u], "real_p95" + u: r["p95" + u],
        "twin_p95" + u: t["p95" + u],
        "bias_pct": bias, "mape_pct": mape, **extra, "ks": ks,
        "n_eff": round(ci["n_eff"], 1), "n_eff_twin": round(ci["n_eff_twin"], 1),
        "confidence": confidence, "interval_method": method,
        "bias_ci_pct": [_finite(ci["lo"] * 100.0), _finite(ci["hi"] * 100.0)],
        "bias_se_pct": _finite(ci["se"] * 100.0), "df": _finite(ci["df"]),
        "mean_verdict": mean_v, "settle": settle,
        "ks_p": p, "ks_n_eff": [round(ne_r, 1), round(ne_t, 1)],
        "w1_pct": _finite(w1), "w1_shape_pct": _finite(w1_shape), "shape_tolerance_pct": shape_tol * 100.0,
        "shape_differs": differs,
        "verdict": verdict,
        "pass": bool(mean_v == "PASS" and not differs),
    }


def overall_verdict(stations: list[dict]) -> str:
    """FAIL where a station's mean fails or its shape differs; else INCONCLUSIVE where one's
    mean is undecided; else PASS."""
    if any(s["mean_verdict"] == "FAIL" or s["shape_differs"] for s in stations):
        return "FAIL"
    if any(s["mean_verdict"] == "INCONCLUSIVE" for s in stations):
        return "INCONCLUSIVE"
    return "PASS"
