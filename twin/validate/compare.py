"""``twin validate``: the twin's cycle times against a real line's, station by station.

The twin's side comes from :mod:`twin.validate.replay` (the same conditions, row by row
or over the same span) and the comparison from :mod:`twin.validate.stats`.

Per station: n, real and twin mean / median / p5 / p95, bias % = (twin - real) /
real x 100 of the means, MAPE (paired per row for cycles logs; between matched
quantiles for completions logs) and the Kolmogorov-Smirnov distance. A station
passes when |bias| <= tolerance. Each station also gets a ``finding`` in plain words (the
mean difference, the spreads, the config term that explains a failing mean or a spread
that differs; :mod:`twin.validate.findings`) with its ``mean_diff_pct``, ``real_cv_pct`` and
``twin_cv_pct``. The takt check compares the real and the
twin's throughput of the last station with takt = available time / demand.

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
from twin.validate.logs import J_PER_WH, MAX_LOG_SPAN_S, RealLog, stoppage_threshold
from twin.validate.replay import (STATIONS, EnergyDraws, RobotTimeModel, conditions, idle_before, replay_cycles,
                                  simulate_span, station_kinds, working_span)
from twin.validate.calibrate import FITTED_FATIGUE_MODELS, fit_operators
from twin.validate.findings import largest_deviation, station_finding
from twin.validate.stats import station_stats

__all__ = ["validate"]

_ENERGY_RATIO_NOTE = 1e-3
"""A table swept at a time scale more than this (relative) off the config's is noted for energies."""


def _energy_result(log: RealLog, cfg: TwinConfig, kind: np.ndarray, parts: EnergyDraws, robot_name: str,
                   tolerance: float, samples: dict, cond=None) -> dict:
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
        out["stations"][robot_name] = station_stats(real[have], twin[have], True, tolerance, unit="wh")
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
        if st == "human" and not s["pass"] and cond is not None and cfg.human.fatigue_model in FITTED_FATIGUE_MODELS:
            ops, _ = fit_operators(log, cfg, cond, kind == 1, human_wait_s, progress)
            human_fit = largest_deviation(cfg.operators, ops, Calendar(cfg.line).names)
        real, twin = samples[name][:2]
        s.update(station_finding(st, s, real, twin, human_fit))


def validate(log: RealLog, cfg: TwinConfig, backend, robot: RobotTimeModel, station_map: dict[str, str],
             tolerance: float, seed: int = 0, progress: bool = True) -> tuple[dict, dict]:
    """The comparison as the ``twin validate --json`` object (module docstring),
    and the real and twin samples per station (for plots). ``progress``: a bar
    of rows done on a terminal, for large logs."""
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
    line = None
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
            m = kind == k
            stations[station_map[st]] = station_stats(real[m], twin[m], True, tolerance)
            samples[station_map[st]] = (real[m], twin[m])
        if log.energy_j is not None:
            energy = _energy_result(log, cfg, kind, parts, station_map["robot"], tolerance, samples, cond)
            if abs(robot.ratio - 1.0) > _ENERGY_RATIO_NOTE:
                fallbacks = [*fallbacks, (f"energy: the robot's table was swept at {1.0 / robot.ratio:.4g} x the "
                                          "config's time scale; its drive energy of the moves is used as it is "
                                          "(times rescaled)")]
    else:
        fallbacks = [f"conditions: a completions log has none; the twin's line runs with the config's calendar "
                     f"and SF = {cfg.robot.initial_speed}"]
        line = simulate_span(cfg, backend, span, start_wd, seed, trace=True)
        for k, st in enumerate(STATIONS):
            ends = np.array(sorted(r.t_end_s for r in line.trace if r.station == st))
            g = np.diff(ends)
            g = g[g <= stoppage_threshold(g)]
            if not g.size:
                raise TwinError(f"log {log.path} spans only {span:g} s, in which the twin's line completes fewer "
                                f"than two products at its {st} station; give a longer log")
            real = log.duration[kind == k]
            stations[station_map[st]] = station_stats(real, g, False, tolerance)
            samples[station_map[st]] = (real, g)
    _add_findings(stations, samples, station_map, log, cfg, cond if log.format == "cycles" else None, kind,
                  details.get("human_wait_s") if log.format == "cycles" else None, progress)
    takt = 3600.0 / cfg.line.target_per_hour
    if line is None:  # a completions log already ran the twin's line over this span
        line = simulate_span(cfg, backend, span, start_wd, seed, trace=False)
    last = station_map["human"]
    hours = span / 3600.0
    # Products the last station finished: its cycles, or (completions) every completion it logged.
    finished = counts[last] if log.format == "cycles" else counts[last] + log.stoppages.get(last, 0) + 1
    result = {
        "format": log.format,
        "rows": log.rows_read,
        "stations": stations,
        "takt": {
            "takt_s": takt,
            "demand_per_h": cfg.line.target_per_hour,
            "real_throughput_per_h": finished / hours,
            "twin_throughput_per_h": line.counters.finished / hours,
            "available_h": hours,
        },
        "fallbacks": fallbacks,
        "dropped": {"stoppages": log.stoppages, "rows_of_unmapped_stations": int(np.sum(kind < 0)),
                    "unmapped_stations": ignored},
        "tolerance_pct": tolerance * 100.0,
    }
    if energy is not None:
        result["energy"] = energy
    if safety is not None:
        result["safety"] = safety
    if line_check is not None:
        result["shift_labels"] = line_check
    result["takt"]["real_meets_takt"] = result["takt"]["real_throughput_per_h"] >= cfg.line.target_per_hour
    result["takt"]["twin_meets_takt"] = result["takt"]["twin_throughput_per_h"] >= cfg.line.target_per_hour
    result["pass"] = all(s["pass"] for s in stations.values()) and (
        energy is None or all(s["pass"] for s in energy["stations"].values()))
    return result, samples
