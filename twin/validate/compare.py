"""``twin validate``: the twin's cycle times against a real line's, station by station.

The twin's side comes from :mod:`twin.validate.replay` (the same conditions, row by row
or over the same span) and the comparison from :mod:`twin.validate.stats`.

Per station: n, real and twin mean / median / p5 / p95, bias % = (twin - real) /
real x 100 of the means, MAPE (paired per row for cycles logs; between matched
quantiles for completions logs), the Kolmogorov-Smirnov distance with its p-value and the
Wasserstein-1 distance. A station's ``verdict`` comes from an equivalence test of the bias
(its confidence interval, from the effective number of cycles, held inside +- the
tolerance: PASS, FAIL or INCONCLUSIVE with the cycles that would settle it) and a
distribution check beside it (SHAPE DIFFERS where the distributions differ significantly and
by more than the tolerance); :mod:`twin.validate.stats` has the formulas, and the result's
``verdict`` is FAIL where a station fails or its shape differs, INCONCLUSIVE where one is
undecided, else PASS (``pass``: a PASS). The values go to the statistics in time order.
Each station also gets a ``finding`` in plain words (the
mean difference, the spreads, the config term that explains a failing mean or a spread
that differs; :mod:`twin.validate.findings`) with its ``mean_diff_pct``, ``real_cv_pct`` and
``twin_cv_pct``. The takt check compares the real and the
twin's throughput of the last station with takt = available time / demand: the real rate
over the planned time the log observed (its first start to its last end, days off and the
time between shifts left out), the twin's over the same window of its own run
(``twin_throughput_over``: ``window``; ``run``, its whole run, only where the twin completed nothing
or the log observed no time).

**Scale.** The twin's line over the log's span keeps only its completion times, 8 bytes a
cycle (:func:`twin.validate.replay.simulate_ends`), and the statistics run in bounded pieces
(:mod:`twin.validate.stats`), so a log of 10 million rows (8 years of 50 s cycles) is compared
in under 1 GB, 0.92 GB (docs/benchmarks.md, "Reading a plant's log").

The blocked wait of a trace's robot rows (``idle_before_s``) is taken off the rows of the
station the map names the robot (:func:`twin.validate.logs.for_station_map`), and the
stoppages, gaps and missing products set aside are listed (:mod:`twin.validate.gaps`).

**Energy** (a cycles log with an energy column): each robot row with a reading
is paired with the electrical energy of the very twin cycle drawn for its
cycle time (:meth:`twin.validate.replay.RobotTimeModel.draw`), priced with the
config's ``[energy]`` powers and efficiency. The same statistics in Wh, under the
result's ``energy`` key, which also counts the robot rows without a reading and the
readings on other stations (not compared: the twin meters the robot cell only); the
energy passes like a station and counts in ``pass``.
"""

from __future__ import annotations

import math

import numpy as np

from twin.config import DAYS, TwinConfig
from twin.errors import TwinError
from twin.human.calendar import Calendar
from twin.validate.gaps import set_aside
from twin.validate.logs import J_PER_WH, MAX_LOG_SPAN_S, RealLog, for_station_map, stoppage_threshold
from twin.validate.replay import (STATIONS, EnergyDraws, RobotTimeModel, conditions, idle_before, observed_span,
                                  observed_window, planned_at, replay_cycles, simulate_ends, station_kinds,
                                  working_span)
from twin.validate.calibrate import FITTED_FATIGUE_MODELS, fit_operators
from twin.validate.findings import largest_deviation, station_finding
from twin.validate.stats import CONFIDENCE, overall_verdict, station_stats

__all__ = ["validate"]

_ENERGY_RATIO_NOTE = 1e-3
"""A table swept at a time scale more than this (relative) off the config's is noted for energies."""


def _energy_result(log: RealLog, cfg: TwinConfig, kind: np.ndarray, parts: EnergyDraws, robot_name: str,
                   tolerance: float, samples: dict, cond=None, confidence: float = CONFIDENCE) -> dict:
    """The ``energy`` object of :func:`validate`: the robot rows' readings [Wh] against the
    twin's energies of the same draws ``parts`` (robot rows in row order), and the counts.
    A reading booked ``since_previous`` (``log.energy_booking``) is compared with the twin's
    cycle and the robot's idle before it (:func:`idle_before`, ``cond`` placing the rows)."""
    robot_rows = np.flatnonzero(kind == 0)
    wait = log.wait_s[robot_rows] if log.wait_s is not None else np.zeros(len(robot_rows))
    idle = idle_before(log, robot_rows, cond)
    if log.energy_booking == "since_previous":
        wait = wait + idle
    twin = parts.with_waits(wait).priced_j(cfg.energy) / J_PER_WH
    real = log.energy_j[robot_rows] / J_PER_WH
    have = np.isfinite(real)
    out = {
        "unit": "Wh", "column": log.energy_column, "robot_rows": int(len(robot_rows)), "compared": int(have.sum()),
        "robot_rows_without_energy": int((~have).sum()),
        "readings_of_other_stations": int(np.sum(np.isfinite(log.energy_j) & (kind != 0))),
        "stations": {},
    }
    if have.any():
        order = np.argsort(log.start[robot_rows][have], kind="stable")  # time order for the statistics
        out["stations"][robot_name] = station_stats(real[have][order], twin[have][order], True, tolerance,
                                                    unit="wh", confidence=confidence)
        samples[f"{robot_name}_energy"] = (real[have], twin[have], "energy per cycle [Wh]")
    e = cfg.energy
    wh = (e.standby_w * idle + parts.hold_w * idle / e.drive_efficiency) / J_PER_WH
    out["booking"] = log.energy_booking
    out["idle_before"] = {"seconds": float(idle.sum()), "cycles_after_idle": int((idle > 0).sum()),
                          "wh_per_cycle": float(wh.mean()) if len(wh) else 0.0,
                          "included": log.energy_booking == "since_previous"}
    return out


def _add_findings(stations: dict, samples: dict, station_map: dict[str, str], log: RealLog, cfg: TwinConfig,
                  cond, kind: np.ndarray, human_wait_s, progress: bool) -> None:
    """Each station's plain-words finding (:func:`twin.validate.findings.station_finding`) into its
    result. A failing human station of a cycles log (``cond`` given) is fitted as ``twin calibrate``
    fits eq. 4 (its rows' work less their replayed waits ``human_wait_s``), and the finding names
    the term the fit moves furthest."""
    for st in STATIONS:
        name = station_map[st]
        s = stations[name]
        human_fit = None
        fit = cond is not None and cfg.human.fatigue_model in FITTED_FATIGUE_MODELS
        off = s["mean_verdict"] == "FAIL" or (s.get("settle") or {}).get("toward") == "FAIL"
        if st == "human" and off and fit:
            ops, _ = fit_operators(log, cfg, cond, kind == 1, human_wait_s, progress)
            human_fit = largest_deviation(cfg.operators, ops, Calendar(cfg.line).names)
        real, twin = samples[name][:2]
        s.update(station_finding(st, s, real, twin, human_fit))


def validate(log: RealLog, cfg: TwinConfig, backend, robot: RobotTimeModel, station_map: dict[str, str],
             tolerance: float, seed: int = 0, progress: bool = True, confidence: float = CONFIDENCE,
             shape_tolerance: float | None = None) -> tuple[dict, dict]:
    """The comparison as the ``twin validate --json`` object (module docstring),
    and the real and twin samples per station (for plots). ``progress``: a bar
    of rows done on a terminal, for large logs. ``confidence``: of the bias's interval (0.5 ..
    0.999); ``shape_tolerance``: the relative W1 of the shapes beyond which a significant
    difference flags a station (a fraction; default ``tolerance``)."""
    if not (isinstance(confidence, float | int) and 0.5 <= confidence <= 0.999):
        raise TwinError(f"the confidence must be a number from 0.5 to 0.999, got {confidence!r}")
    if shape_tolerance is not None and not (math.isfinite(shape_tolerance) and 0 < shape_tolerance <= 1):
        raise TwinError(f"the shape tolerance must be a fraction above 0 and at most 1, got {shape_tolerance!r}")
    log = for_station_map(log, station_map["robot"])
    stat = {"confidence": float(confidence), "shape_tolerance": shape_tolerance}
    rng = np.random.default_rng(seed)
    counts = log.counts()
    names = {name for name, c in counts.items() if c}
    for twin_name, real_name in station_map.items():
        if real_name not in names:
            raise log.no_cycles_error(real_name, twin_name)
    kind = station_kinds(log, station_map)
    ignored = sorted(names - set(station_map.values()))
    span, first_weekday = working_span(log, cfg)
    if not (math.isfinite(span) and 0 < span <= MAX_LOG_SPAN_S):
        raise TwinError(f"log {log.path} spans {span:g} s; a log must span a finite time of at most 10 years")
    stations, fallbacks, samples = {}, [], {}
    start_wd = DAYS.index(cfg.line.start_weekday) if first_weekday is None else first_weekday
    line = twin_ends = None
    energy = None
    safety = None
    line_check = None
    cond, details = None, {}
    if log.format == "cycles":
        cond = conditions(log, cfg)
        fallbacks = cond.fallbacks
        line_check = cond.shift_check
        if log.energy_j is not None:
            twin, parts = replay_cycles(log, cond, cfg, robot, kind, rng, progress, energy=True, details=details)
        else:
            twin = replay_cycles(log, cond, cfg, robot, kind, rng, progress, details=details)
        safety = details["safety"]
        if safety["note"]:
            fallbacks = [*fallbacks, safety["note"]]
        real = log.duration
        for k, st in enumerate(STATIONS):
            m = np.flatnonzero(kind == k)
            m = m[np.argsort(log.start[m], kind="stable")]  # time order: consecutive cycles' correlation
            stations[station_map[st]] = station_stats(real[m], twin[m], True, tolerance, **stat)
            samples[station_map[st]] = (real[m], twin[m])
        if log.energy_j is not None:
            energy = _energy_result(log, cfg, kind, parts, station_map["robot"], tolerance, samples, cond,
                                    float(confidence))
            if abs(robot.ratio - 1.0) > _ENERGY_RATIO_NOTE:
                fallbacks = [*fallbacks, (f"energy: the robot's table was swept at {1.0 / robot.ratio:.4g} x the "
                                          "config's time scale; its drive energy of the moves is used as it is "
                                          "(times rescaled)")]
    else:
        fallbacks = [f"conditions: a completions log has none; the twin's line runs with the config's calendar "
                     f"and SF = {cfg.robot.initial_speed}"]
        line, twin_ends = simulate_ends(cfg, backend, span, start_wd, seed)
        for k, st in enumerate(STATIONS):
            ends = twin_ends[st]
            g = np.diff(ends)
            keep = g <= stoppage_threshold(g)
            g, g_end = g[keep], ends[1:][keep]
            if not g.size:
                raise TwinError(f"log {log.path} spans only {span:g} s, in which the twin's line completes fewer "
                                f"than two products at its {st} station; give a longer log")
            m = np.flatnonzero(kind == k)
            m = m[np.argsort(log.start[m], kind="stable")]
            real = log.end[m] - log.start[m]  # (log.duration would make all rows' first: 80 MB at 10 million)
            # Each gap's end on the twin's clock (planned line time), to pair the two by the time of the shift.
            real_end = planned_at(log, cfg, log.clock[m] + real)
            stations[station_map[st]] = station_stats(real, g, False, tolerance, **stat, times=(real_end, g_end))
            samples[station_map[st]] = (real, g)
    _add_findings(stations, samples, station_map, log, cfg, cond if log.format == "cycles" else None, kind,
                  details.get("human_wait_s") if log.format == "cycles" else None, progress)
    takt = 3600.0 / cfg.line.target_per_hour
    if line is None:  # a completions log already ran the twin's line over this span
        # Its completion times give the twin's completions over the log's observed window.
        line, twin_ends = simulate_ends(cfg, backend, span, start_wd, seed)
    last = station_map["human"]
    hours = span / 3600.0
    # Products the last station finished over the planned time the log observed it: its cycles,
    # or (completions) the gaps between its completions, stoppages included.
    last_rows = log.rows_of(last)
    finished = counts[last] if log.format == "cycles" else counts[last] + log.stoppages.get(last, 0)
    observed_h = observed_span(log, cfg, last_rows) / 3600.0
    twin_rate, twin_over = line.counters.finished / hours, "run"
    if (twin_ends["robot"].size or twin_ends["human"].size) and observed_h > 0:
        a, b = observed_window(log, cfg, last_rows)
        ends = twin_ends["human"]
        twin_rate, twin_over = float(np.sum((ends > a + 1e-9) & (ends <= b + 1e-9))) / observed_h, "window"
    aside = set_aside(log, cfg, cond, station_map)
    stoppages = (dict(log.stoppages) if log.format == "completions"
                 else {n: c for n, c in aside["gaps_count"].items()})
    result = {
        "format": log.format,
        "rows": log.rows_read,
        "stations": stations,
        "takt": {
            "takt_s": takt,
            "demand_per_h": cfg.line.target_per_hour,
            "real_throughput_per_h": finished / observed_h if observed_h > 0 else None,
            "twin_throughput_per_h": twin_rate,
            "twin_throughput_over": twin_over,
            "available_h": hours,
            "real_observed_h": observed_h,
            "real_finished": int(finished),
        },
        "fallbacks": fallbacks,
        "dropped": {"stoppages": stoppages, "rows_of_unmapped_stations": int(np.sum(kind < 0)),
                    "unmapped_stations": ignored, **aside},
        "tolerance_pct": tolerance * 100.0,
        "confidence": float(confidence),
    }
    if energy is not None:
        result["energy"] = energy
    if safety is not None:
        result["safety"] = safety
    if line_check is not None:
        result["shift_labels"] = line_check
    rate = result["takt"]["real_throughput_per_h"]
    result["takt"]["real_meets_takt"] = rate is not None and rate >= cfg.line.target_per_hour
    result["takt"]["twin_meets_takt"] = result["takt"]["twin_throughput_per_h"] >= cfg.line.target_per_hour
    judged = [*stations.values(), *((energy or {}).get("stations") or {}).values()]
    result["verdict"] = overall_verdict(judged)
    result["pass"] = result["verdict"] == "PASS"
    return result, samples
