"""``twin validate``: the twin's cycle times against a real line's, station by station.

Under the same conditions: for a **cycles** log, every real cycle is paired with
a twin cycle drawn for the same station, speed factor, operator, weekday, shift
and time in the shift (robot: the calibrated table, i.e. the physics; human:
eq. 4). For a **completions** log the twin's line runs over the same span and
its completion gaps are compared with the real ones (the gaps include any
blocked or starved time, on both sides).

Per station: n, real and twin mean / median / p5 / p95, bias % = (twin - real) /
real x 100 of the means, MAPE (paired per row for cycles logs; between matched
quantiles for completions logs) and the Kolmogorov-Smirnov distance. A station
passes when |bias| <= tolerance. The takt check compares the real and the
twin's throughput of the last station with takt = available time / demand.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from twin.config import WEEKDAYS, TwinConfig
from twin.errors import TwinError
from twin.human.calendar import Calendar, rotate_order
from twin.human.station import eq4_cycle_time
from twin.line.sim import Line
from twin.control.controllers import StaticController
from twin.robot.table import CycleTable
from twin.validate.logs import RealLog

__all__ = ["Conditions", "conditions", "RobotTimeModel", "twin_cycle_times", "validate", "ks_distance"]

STATIONS = ("robot", "human")


@dataclasses.dataclass
class Conditions:
    """Per-row conditions (n,) and which of them fell back to defaults."""

    weekday: np.ndarray
    shift: np.ndarray
    operator: np.ndarray
    progress: np.ndarray
    """Fraction of the shift elapsed at the cycle's start."""
    speed_factor: np.ndarray
    fallbacks: list[str]


def conditions(log: RealLog, cfg: TwinConfig) -> Conditions:
    """The operator, weekday, shift and SF of each row, from the log or, where a
    column is missing (or a cell empty), from the calendar and the config."""
    shift_s = cfg.line.shift_hours * 3600.0
    t = log.start
    fallbacks = []
    if log.iso:
        # Real time: weekday from the date; the AM shift starts at day_start_hour.
        from datetime import datetime

        days = np.floor(t / 86400.0).astype(int)
        wd_cal = np.array([datetime.fromtimestamp(log.epoch + 86400.0 * d + 43200.0).weekday() for d in days])
        sh_cal = np.minimum(((t - days * 86400.0) // shift_s).astype(int), 2)
        first_monday = days - wd_cal
        week = (first_monday - first_monday.min()) // 7
        progress = ((t - days * 86400.0) - sh_cal * shift_s) / shift_s
    else:
        cal = Calendar(cfg.line)
        idx = (t // shift_s).astype(int)
        slots = [cal.shift(int(i)) for i in idx]
        wd_cal = np.array([s.weekday for s in slots])
        sh_cal = np.array([s.shift for s in slots])
        week = np.array([s.week for s in slots])
        progress = (t - idx * shift_s) / shift_s
    if np.any(wd_cal > 4):
        raise TwinError(f"log {log.path} has cycles on a weekend day; the twin's calendar runs Monday to Friday")
    order = [rotate_order(cfg.line.shift_order, int(w)) for w in range(int(week.max()) + 1)]
    op_cal = np.array([int(order[w][s]) for w, s in zip(week, sh_cal)])

    def pick(column, calendar, name):
        if column is None:
            fallbacks.append(f"{name}: no column, taken from the calendar")
            return calendar
        missing = column < 0
        if missing.any():
            fallbacks.append(f"{name}: {int(missing.sum())} empty cells taken from the calendar")
        return np.where(missing, calendar, column)

    weekday = pick(log.weekday, wd_cal, "weekday")
    shift = pick(log.shift, sh_cal, "shift")
    operator = pick(log.operator, op_cal, "operator")
    if log.speed_factor is None:
        fallbacks.append(f"speed_factor: no column, SF = {cfg.robot.initial_speed} assumed")
        sf = np.full(len(t), cfg.robot.initial_speed)
    else:
        sf = np.where(log.speed_factor > 0, log.speed_factor, cfg.robot.initial_speed)
    known = {op.id for op in cfg.operators}
    unknown = sorted(set(operator.tolist()) - known)
    if unknown:
        raise TwinError(f"log {log.path} names operator {unknown[0]}, which the config lacks; add an "
                        "[[operators]] entry for it (twin calibrate can fit its base time)")
    return Conditions(weekday, shift, operator, np.clip(progress, 0.0, 1.0), sf, fallbacks)


class RobotTimeModel:
    """Robot cycle times for any ``robot.time_scale`` from one physics-swept table.

    Below the joint limits every move's duration is its nominal time x
    time_scale / SF, while the vacuum and press dwells and the cure are fixed;
    so CT(SF; s) = cure + dwell + (s / s0) (CT_table(SF) - cure - dwell), s0
    being the table's scale. (Validating a calibrated config needs no new sweep.)
    """

    def __init__(self, table: CycleTable, table_time_scale: float, cfg: TwinConfig) -> None:
        from twin.motion.routine import MotionParams

        p = MotionParams()
        self.table = table
        self.ratio = cfg.robot.time_scale / table_time_scale
        self.cure = cfg.robot.cure_s
        self.dwell = p.fixed_dwell_s

    def sample(self, sf: float, rng: np.random.Generator) -> float:
        pre, place, scrapped, cured = self.table.sample(sf, rng)
        motion = pre + place
        if scrapped:
            return motion * self.ratio + (self.cure if cured else 0.0)
        return self.cure + self.dwell + self.ratio * (motion - self.dwell)

    def motion(self, sf: float) -> float:
        """Scaled part (s0 units) of the mean cycle time at ``sf`` [s]."""
        return self.table.mean_cycle_time(sf, 0.0) - self.dwell


def twin_cycle_times(log: RealLog, cond: Conditions, cfg: TwinConfig, robot: RobotTimeModel,
                     station_of: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A twin cycle time (n,) [s] for every row of a cycles log, same conditions."""
    ops = {op.id: op for op in cfg.operators}
    out = np.empty(len(station_of))
    cv = cfg.human.variability_cv
    sigma = math.sqrt(math.log1p(cv * cv)) if cv > 0 else 0.0
    for i, st in enumerate(station_of):
        if st == "robot":
            out[i] = robot.sample(float(cond.speed_factor[i]), rng)
        else:
            op = ops[int(cond.operator[i])]
            fm = 1.0 + (op.fatigue_end - 1.0) * cond.progress[i]
            ct = eq4_cycle_time(op, int(cond.weekday[i]), int(cond.shift[i]), fm)
            if sigma:
                ct *= math.exp(rng.normal(-0.5 * sigma * sigma, sigma))
            out[i] = ct
    return out


def ks_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Two-sample Kolmogorov-Smirnov statistic: max |F_a - F_b|, with times taken to
    the millisecond (a log's resolution at best), so equal times tie."""
    a, b = np.sort(np.round(a, 3)), np.sort(np.round(b, 3))
    grid = np.concatenate([a, b])
    fa = np.searchsorted(a, grid, side="right") / len(a)
    fb = np.searchsorted(b, grid, side="right") / len(b)
    return float(np.max(np.abs(fa - fb)))


def _summary(x: np.ndarray) -> dict:
    return {"mean_s": float(np.mean(x)), "median_s": float(np.median(x)),
            "p5_s": float(np.percentile(x, 5)), "p95_s": float(np.percentile(x, 95))}


def _station_stats(real: np.ndarray, twin: np.ndarray, paired: bool, tolerance: float) -> dict:
    r, t = _summary(real), _summary(twin)
    bias = (t["mean_s"] - r["mean_s"]) / r["mean_s"] * 100.0
    if paired:
        mape = float(np.mean(np.abs(twin - real) / real) * 100.0)
    else:
        q = np.linspace(0.5, 99.5, 100)
        qr, qt = np.percentile(real, q), np.percentile(twin, q)
        mape = float(np.mean(np.abs(qt - qr) / qr) * 100.0)
    return {
        "n": int(len(real)), "n_twin": int(len(twin)),
        "real_mean_s": r["mean_s"], "twin_mean_s": t["mean_s"],
        "real_median_s": r["median_s"], "twin_median_s": t["median_s"],
        "real_p5_s": r["p5_s"], "twin_p5_s": t["p5_s"], "real_p95_s": r["p95_s"], "twin_p95_s": t["p95_s"],
        "bias_pct": bias, "mape_pct": mape, "ks": ks_distance(real, twin),
        "pass": bool(abs(bias) <= tolerance * 100.0),
    }


def _simulate_span(cfg: TwinConfig, backend, span_s: float, start_weekday: int, seed: int) -> Line:
    line_cfg = dataclasses.replace(cfg.line, start_weekday=WEEKDAYS[start_weekday])
    c = dataclasses.replace(cfg, line=line_cfg)
    line = Line(c, backend, np.random.default_rng(seed), horizon_s=span_s)
    line.run(StaticController(cfg.robot.initial_speed))
    return line


def validate(log: RealLog, cfg: TwinConfig, backend, robot: RobotTimeModel, station_map: dict[str, str],
             tolerance: float, seed: int = 0) -> tuple[dict, dict]:
    """The comparison as the ``twin validate --json`` object (module docstring),
    and the real and twin samples per station (for plots)."""
    rng = np.random.default_rng(seed)
    names = set(log.station.tolist())
    for twin_name, real_name in station_map.items():
        if real_name not in names:
            raise TwinError(f"log {log.path} has no cycles for station {real_name!r} (mapped to the twin's "
                            f"{twin_name}; a completions log needs two completions of it); its stations are "
                            f"{', '.join(sorted(names))}; fix --station-map or the log")
    to_twin = {real: twin for twin, real in station_map.items()}
    station_of = np.array([to_twin.get(s, "") for s in log.station.tolist()])
    ignored = sorted({s for s in log.station.tolist() if s not in to_twin})
    span = float(log.end.max() - min(0.0, float(log.start.min())))
    stations, fallbacks, samples = {}, [], {}
    start_wd = WEEKDAYS.index(cfg.line.start_weekday)
    line = None
    if log.format == "cycles":
        keep = station_of != ""
        cond = conditions(log, cfg)
        fallbacks = cond.fallbacks
        twin = np.full(len(station_of), np.nan)
        twin[keep] = twin_cycle_times(log, Conditions(cond.weekday[keep], cond.shift[keep], cond.operator[keep],
                                                      cond.progress[keep], cond.speed_factor[keep], []),
                                      cfg, robot, station_of[keep], rng)
        real = log.duration
        for st in STATIONS:
            m = station_of == st
            stations[station_map[st]] = _station_stats(real[m], twin[m], True, tolerance)
            samples[station_map[st]] = (real[m], twin[m])
        if log.iso:
            start_wd = int(cond.weekday[np.argmin(log.start)])
    else:
        fallbacks = [f"conditions: a completions log has none; the twin's line runs with the config's calendar "
                     f"and SF = {cfg.robot.initial_speed}"]
        line = _simulate_span(cfg, backend, span, start_wd, seed)
        gaps = {}
        for st in STATIONS:
            ends = np.array(sorted(r[1] for r in line.trace if r[2] == st))
            g = np.diff(ends)
            real = log.duration[station_of == st]
            threshold = 5.0 * float(np.median(g)) if g.size else np.inf
            gaps[st] = g[g <= threshold]
            stations[station_map[st]] = _station_stats(real, gaps[st], False, tolerance)
            samples[station_map[st]] = (real, gaps[st])
    takt = 3600.0 / cfg.line.target_per_hour
    if line is None:  # a completions log already ran the twin's line over this span
        line = _simulate_span(cfg, backend, span, start_wd, seed)
    last = station_map["human"]
    hours = span / 3600.0
    result = {
        "format": log.format,
        "rows": log.rows_read,
        "stations": stations,
        "takt": {
            "takt_s": takt,
            "demand_per_h": cfg.line.target_per_hour,
            "real_throughput_per_h": float(np.sum(log.station == last)) / hours,
            "twin_throughput_per_h": line.counters.finished / hours,
            "available_h": hours,
        },
        "fallbacks": fallbacks,
        "dropped": {"stoppages": log.stoppages, "rows_of_unmapped_stations": int(np.sum(station_of == "")),
                    "unmapped_stations": ignored},
        "tolerance_pct": tolerance * 100.0,
    }
    result["takt"]["real_meets_takt"] = result["takt"]["real_throughput_per_h"] >= cfg.line.target_per_hour
    result["takt"]["twin_meets_takt"] = result["takt"]["twin_throughput_per_h"] >= cfg.line.target_per_hour
    result["pass"] = all(s["pass"] for s in stations.values())
    return result, samples
