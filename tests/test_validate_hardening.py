"""Validation hardening: numbers and times in logs, one human model, real time zones, large logs."""

import csv
import dataclasses
import inspect
import json
import math
import os
import re
import subprocess
import sys
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest

from twin.config import load_config
from twin.control import StaticController
from twin.errors import TwinError
from twin.human.station import HumanStation
from twin.line import Line
from twin.line.sim import write_trace
from twin.motion.routine import MotionParams
from twin.validate import compare, logs, parse_station_map, replay, robot_time_model, sources
from twin.validate.calibrate import Fit, calibrate
from twin.validate.compare import validate
from twin.validate.replay import conditions, replay_human
from twin.validate.stats import ks_distance
from twin.validate.logs import MAX_LOG_SPAN_S, read_log, stoppage_threshold

from helpers import run_twin


ROBOT_ALONE = Path(__file__).parent / "configs" / "robot_alone.toml"
"""The validation tests' line: the robot alone, without the safety function (their logs
come from it; with a mode on, every fitted config would cost a slowdown sweep)."""


def _cfg(path=None, overrides=None):
    """The config at ``path`` (default: the default config) with the robot alone."""
    return load_config(path, overrides={"safety": {"mode": "off"}, **(overrides or {})})

ROOT = Path(__file__).resolve().parents[1]


def _write(tmp_path, text, name="log.csv", encoding="utf-8"):
    path = tmp_path / name
    path.write_bytes(text.encode(encoding))
    return path


def _validate(path, cfg, **kw):
    from twin.robot.backends import CalibratedBackend

    model, _ = robot_time_model(cfg)
    log = read_log(path, day_start_hour=cfg.line.day_start_hour, progress=False)
    return validate(log, cfg, CalibratedBackend(cfg, table=model.table), model, parse_station_map(None), 0.05,
                    progress=False, **kw)[0]


def _trace(tmp_path, calibrated, cfg, days=2, seed=0, name="trace.csv"):
    line = Line(cfg, calibrated, np.random.default_rng(seed), days=days)
    line.run(StaticController())
    path = tmp_path / name
    write_trace(path, line.trace)
    return path, line


# -- 1. numbers in logs ----------------------------------------------------------------------

CYCLES = "station,start,end\nrobot,0,50\n"


@pytest.mark.parametrize(
    "text, message",
    [
        (CYCLES + "robot,nan,100\n", "line 3, column start: 'nan' is not a finite time"),
        (CYCLES + "robot,50,inf\n", "line 3, column end: 'inf' is not a finite time"),
        (CYCLES + "robot,-inf,100\n", "line 3, column start: '-inf' is not a finite time"),
        (CYCLES + "robot,50,1e300\n", "line 3, column end: 1e300 s is out of range"),
        (CYCLES + f"robot,50,{MAX_LOG_SPAN_S * 1.01:.0f}\n", "line 3, column end: .* is out of range"),
        (CYCLES + "robot,-10,20\n", "line 3, column start: -10 is negative"),
        ("station,timestamp\nrobot,10\nrobot,NaN\n", "line 3, column timestamp: 'NaN' is not a finite time"),
        ("station,timestamp\nrobot,10\nrobot,-5\n", "line 3, column timestamp: -5 is negative"),
        (("station,start,end\nrobot,2026-03-02T06:00:00,2026-03-02T06:00:50\n"
          "robot,3026-03-02T06:00:00,3026-03-02T06:00:50\n"), "line 3, column start: .*year 3026 is out of range"),
        (("station,start,end\nrobot,1901-03-04T06:00:00,1901-03-04T06:00:50\n"
          "robot,2026-03-02T06:00:00,2026-03-02T06:00:50\n"), "line 3: the log spans 125.0 years from line 2"),
        ("station,start,end\nrobot,١٢,50\n", "line 2, column start: '١٢' is neither seconds nor"),
        ("station,start,end,speed_factor\nrobot,0,50,5.0\n",
         (f"line 2, column speed_factor: 5 is outside the cell's physical range "
          f"{MotionParams().cell_sf_min:g} .. {MotionParams().cell_sf_max:g}")),
        ("station,start,end,speed_factor\nrobot,0,50,0.4\n", "line 2, column speed_factor: 0.4 is outside"),
        ("station,start,end,speed_factor\nrobot,0,50,nan\n", "line 2, column speed_factor: 'nan' is not a finite"),
        ("station,start,end,speed_factor\nrobot,0,50,fast\n", "line 2, column speed_factor: 'fast' is not a number"),
        ("station,start,end,idle_before_s\nrobot,0,50,nan\n", "line 2, column idle_before_s: 'nan' is not a finite"),
        ("station,start,end,idle_before_s\nrobot,0,50,-1\n", "line 2, column idle_before_s: -1 is negative"),
        ("station,start,end,idle_before_s\nrobot,0,50,50\n",
         "line 2, column idle_before_s: the wait 50 s is not shorter than the row's duration 50 s"),
        ("station,start,end,operator\nrobot,0,50,١\n", "line 2, column operator: '١' names no operator of the config"),
        ("station,start,end,operator\nrobot,0,50,+1\n", "line 2, column operator: '\\+1' names no operator"),
        ("station,start,end,operator\nrobot,0,50,1.0\n", "line 2, column operator: '1.0' names no operator"),
        ("station,start,end,weekday\nrobot,0,50,monkey\n", re.escape("line 2, column weekday: 'monkey' is not a weekday (mon .. sun)")),
        ("station,start,end,weekday\nrobot,0,50,sat\n", re.escape("line 2, column weekday: 'sat' is not a working day of the config (line.working_days: mon, tue, "
                   "wed, thu, fri)")),
        ("station,start,end\n,0,50\n", "line 2, column station: the station name is empty"),
        ("station,start,end,start\nrobot,0,50,0\n", "line 1: column 'start' appears twice"),
        ("station,start,end\nrobot,0,50\n\nrobot,50,100\n", "line 3: a blank line before more rows"),
        # A row of blank cells is blank too, its first cell blank or not (the reader looks past the first).
        ("station,start,end\nrobot,0,50\n  , ,\t\nrobot,50,100\n", "line 3: a blank line before more rows"),
        ("\nstation,start,end\nrobot,0,50\n", "line 1: the header is blank"),
        (" , \nstation,start,end\nrobot,0,50\n", "line 1: the header is blank"),
    ],
)
def test_bad_numbers_and_times_give_one_line_errors_naming_line_and_column(tmp_path, text, message):
    with pytest.raises(TwinError, match=message) as info:
        read_log(_write(tmp_path, text), progress=False)
    assert "\n" not in str(info.value) and str(info.value).startswith("log ")


def test_a_nan_timestamp_fails_at_once_instead_of_simulating_forever(tmp_path):
    # Today's bug: the span became NaN and the line simulation never ended.
    path = _write(tmp_path, "station,timestamp\nrobot,10\nrobot,nan\nhuman,30\nhuman,80\n")
    proc = run_twin("validate", "--config", str(ROBOT_ALONE), "--log", str(path))
    assert proc.returncode == 2
    assert proc.stderr.startswith("twin: error: log ") and "line 3, column timestamp" in proc.stderr
    assert proc.stderr.count("\n") == 1


@pytest.mark.parametrize("value", [math.nan, math.inf, 0.0, -5.0])
def test_break_threshold_must_be_finite_and_positive(tmp_path, value):
    path = _write(tmp_path, "station,timestamp\nrobot,10\nrobot,60\n")
    with pytest.raises(TwinError, match="--break-threshold must be a finite number of seconds > 0"):
        read_log(path, break_threshold_s=value, progress=False)


def test_file_errors_are_twin_errors(tmp_path):
    with pytest.raises(TwinError, match="not found"):
        read_log(tmp_path / "missing.csv")
    with pytest.raises(TwinError, match="is not a file"):
        read_log(tmp_path)
    binary = tmp_path / "bin.csv"
    binary.write_bytes(b"station,start,end\nrobot,0,50\nrobot,\xff\xfe,1\n")
    with pytest.raises(TwinError, match="not UTF-8 text"):
        read_log(binary)


def test_station_map_mistakes_are_refused():
    with pytest.raises(TwinError, match="same station 'x'"):
        parse_station_map("robot=x,human=x")
    with pytest.raises(TwinError, match="names robot twice"):
        parse_station_map("robot=a,robot=b")


# -- 2. one human model ------------------------------------------------------------------------

MODELS = [
    {"fatigue_model": "linear"},
    {"fatigue_model": "recovery"},
    {"fatigue_model": "linear", "variability_cv": 0.05},
    {"fatigue_model": "recovery", "variability_cv": 0.05},
]


@pytest.mark.parametrize("human", MODELS, ids=lambda h: "-".join(f"{v}" for v in h.values()))
def test_the_twins_own_trace_validates_with_each_fatigue_model(tmp_path, calibrated, human):
    cfg = _cfg(overrides={"human": human})
    path, _ = _trace(tmp_path, calibrated, cfg, days=3)
    result = _validate(path, cfg)
    assert result["format"] == "cycles" and result["pass"], result["stations"]
    assert abs(result["stations"]["human"]["bias_pct"]) < 0.5
    assert abs(result["stations"]["robot"]["bias_pct"]) < 0.5


def test_validation_replays_the_line_s_own_human_cycle_times(tmp_path, calibrated):
    # No variability: the replay through HumanStation.work_cycle gives back every human cycle of the line.
    cfg = _cfg(overrides={"human": {"fatigue_model": "recovery"}})
    path, _ = _trace(tmp_path, calibrated, cfg, days=1)
    log = read_log(path, progress=False)
    cond = conditions(log, cfg)
    rows = np.flatnonzero(log.rows_of("human"))
    ct, x = replay_human(log, cond, cfg, rows, np.random.default_rng(0))
    np.testing.assert_allclose(ct, log.duration[rows], rtol=1e-6)
    assert 0.0 <= x.min() and x.max() < 1.0 and x.max() > 0.5


def test_start_cycle_is_work_cycle_with_the_slot(calibrated):
    from twin.human.calendar import Calendar

    cfg = _cfg(overrides={"human": {"fatigue_model": "recovery", "variability_cv": 0.1}})
    slot = Calendar(cfg.line).shift(4)
    a, b = HumanStation(cfg), HumanStation(cfg)
    ra, rb = np.random.default_rng(3), np.random.default_rng(3)
    for t in (slot.start_s + 10.0, slot.start_s + 80.0, slot.start_s + 200.0):
        _, ct = a.start_cycle(slot, t, ra)
        assert b.work_cycle(slot.operator_id, slot.weekday, slot.shift, slot.index, slot.start_s, t, rb)[0] == ct


def test_calibrate_fits_the_recovery_model_the_config_names(tmp_path, calibrated):
    cfg = _cfg(overrides={"human": {"fatigue_model": "recovery"}})
    ops = tuple(dataclasses.replace(op, base_ct_s=56.0) if op.id == 2 else op for op in cfg.operators)
    path, _ = _trace(tmp_path, calibrated, dataclasses.replace(cfg, operators=ops), days=3)
    assert not _validate(path, cfg)["pass"]
    log = read_log(path, progress=False)
    model, base = robot_time_model(cfg)
    fitted, _ = calibrate(log, cfg, conditions(log, cfg), model, parse_station_map(None), base, progress=False)
    assert fitted.human.fatigue_model == "recovery"
    assert fitted.operator(2).base_ct_s == pytest.approx(56.0, rel=0.005)
    assert fitted.operator(1).base_ct_s == pytest.approx(40.0, rel=0.005)
    assert fitted.operator(1).fatigue_end == pytest.approx(1.2, abs=0.01)
    result = _validate(path, fitted)
    assert result["pass"] and abs(result["stations"]["human"]["bias_pct"]) < 0.5


def test_calibrate_refuses_a_fatigue_model_it_cannot_fit(tmp_path, calibrated):
    cfg = _cfg()
    cfg = dataclasses.replace(cfg, human=dataclasses.replace(cfg.human, fatigue_model="exotic"))
    log = read_log(_write(tmp_path, "station,start,end\nhuman,0,45\nhuman,45,90\nhuman,90,135\n"), progress=False)
    model, base = robot_time_model(cfg)
    with pytest.raises(TwinError, match="calibrate fits eq. 4 with the linear or recovery fatigue model; "
                                        "human.fatigue_model = 'exotic' cannot be fitted"):
        calibrate(log, cfg, conditions(log, cfg), model, parse_station_map(None), base, progress=False)


# -- 3. calendars in real time zones -----------------------------------------------------------

_READ_SCRIPT = """
import json, sys, time
from twin.config import load_config
from twin.validate.logs import read_log
from twin.validate.replay import conditions
assert time.tzname != ("UTC", "UTC") or sys.argv[2] == "UTC", time.tzname
cfg = load_config(overrides={"safety": {"mode": "off"}})
log = read_log(sys.argv[1], progress=False)
c = conditions(log, cfg)
print(json.dumps({"weekday": c.weekday.tolist(), "shift": c.shift.tolist(), "operator": c.operator.tolist(),
                  "progress": c.progress.round(9).tolist(), "duration": log.duration.round(9).tolist(),
                  "start": log.start.round(9).tolist(), "epoch": log.epoch}))
"""


def _zone(name, posix):
    return name if Path("/usr/share/zoneinfo", name).is_file() else posix


ZONES = ["UTC", _zone("Europe/Berlin", "CET-1CEST,M3.5.0,M10.5.0/3"),
         _zone("America/New_York", "EST5EDT,M3.2.0,M11.1.0")]

# Friday 2026-03-27 and Monday 2026-03-30, around the EU spring change of Sunday 2026-03-29.
DST_NAIVE = """station,start,end
robot,2026-03-27T06:00:00,2026-03-27T06:00:50
human,2026-03-27T06:00:50,2026-03-27T06:01:34
robot,2026-03-27T23:59:30,2026-03-28T00:00:20
robot,2026-03-30T06:30:00,2026-03-30T06:30:50
human,2026-03-30T14:10:00,2026-03-30T14:10:45
"""
DST_AWARE = """station,start,end
robot,2026-03-27T06:00:00+01:00,2026-03-27T06:00:50+01:00
human,2026-03-27T06:00:50+01:00,2026-03-27T06:01:34+01:00
robot,2026-03-27T23:59:30+01:00,2026-03-28T00:00:20+01:00
robot,2026-03-30T06:30:00+02:00,2026-03-30T06:30:50+02:00
human,2026-03-30T14:10:00+02:00,2026-03-30T13:10:45+01:00
"""


def _read_in_zone(path, zone):
    env = dict(os.environ, TZ=zone, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-c", _READ_SCRIPT, str(path), zone], capture_output=True, text=True,
                          env=env, check=True)
    return json.loads(proc.stdout)


@pytest.mark.parametrize("text", [DST_NAIVE, DST_AWARE], ids=["naive", "offsets"])
def test_iso_logs_read_the_same_in_every_machine_time_zone(tmp_path, text):
    path = _write(tmp_path, text)
    results = [_read_in_zone(path, zone) for zone in ZONES]
    assert results[1] == results[0] and results[2] == results[0]
    r = results[0]
    assert r["weekday"] == [4, 4, 4, 0, 0]  # Friday x 3 (23:59 is still Friday's PM shift), then Monday
    assert r["shift"] == [0, 0, 2, 0, 1]
    assert r["operator"] == [1, 1, 3, 2, 3]  # the next week's order is 231
    assert r["duration"] == [50.0, 44.0, 50.0, 50.0, 45.0]
    assert r["progress"][3] == pytest.approx(0.5 / 8)


def test_utc_offsets_give_real_durations_and_wall_clock_conditions(tmp_path):
    naive = read_log(_write(tmp_path, DST_NAIVE, "n.csv"), progress=False)
    aware = read_log(_write(tmp_path, DST_AWARE, "a.csv"), progress=False)
    cfg = _cfg()
    cn, ca = conditions(naive, cfg), conditions(aware, cfg)
    assert cn.weekday.tolist() == ca.weekday.tolist() and cn.shift.tolist() == ca.shift.tolist()
    np.testing.assert_allclose(cn.progress, ca.progress)
    np.testing.assert_allclose(naive.duration, aware.duration)
    # The real instants: Monday 06:30+02:00 is 3 days less an hour after Friday 06:00+01:00.
    assert aware.start[3] - aware.start[0] == pytest.approx(3 * 86400 + 1800 - 3600)
    assert naive.start[3] - naive.start[0] == pytest.approx(3 * 86400 + 1800)
    assert naive.epoch == aware.epoch == (datetime(2026, 3, 27, 6) - datetime(1970, 1, 1)).total_seconds()


def _iso_trace(tmp_path, calibrated, cfg, days, name="iso.csv"):
    """A twin trace with ISO timestamps from Monday 2026-03-02 06:00, weekends skipped
    (a cycle running into a weekend ends its duration later, not after the weekend)."""
    from datetime import timedelta

    path, line = _trace(tmp_path, calibrated, cfg, days=days)
    rows = list(csv.reader(path.read_text().splitlines()))
    for r in rows[1:]:
        day, rest = divmod(float(r[0]), 86400.0)
        start = datetime(2026, 3, 2, 6) + timedelta(days=int(day) // 5 * 7 + int(day) % 5, seconds=rest)
        end = start + timedelta(seconds=float(r[1]) - float(r[0]))
        r[0], r[1] = start.isoformat(timespec="microseconds"), end.isoformat(timespec="microseconds")
    out = tmp_path / name
    out.write_text("\n".join(",".join(r) for r in rows) + "\n")
    return out, line


def test_an_iso_log_over_a_weekend_is_compared_over_its_working_days(tmp_path, calibrated):
    cfg = _cfg()
    path, line = _iso_trace(tmp_path, calibrated, cfg, days=7)  # Monday .. Friday, Monday, Tuesday
    result = _validate(path, cfg)
    assert result["pass"]
    takt = result["takt"]
    assert takt["available_h"] == pytest.approx(7 * 24, abs=0.1)
    assert takt["twin_throughput_per_h"] == pytest.approx(takt["real_throughput_per_h"], rel=0.01)
    assert takt["real_throughput_per_h"] == pytest.approx(line.counters.finished / (7 * 24), rel=0.01)


def test_a_weekend_cycle_names_its_line_and_day(tmp_path):
    path = _write(tmp_path, "station,start,end\nrobot,2026-03-27T06:00:00,2026-03-27T06:00:50\n"
                            "robot,2026-03-28T12:00:00,2026-03-28T12:00:50\n")
    with pytest.raises(TwinError, match="line 3: a cycle on Saturday 2026-03-28"):
        conditions(read_log(path, progress=False), _cfg())


def test_mixed_offset_and_naive_timestamps_are_refused(tmp_path):
    path = _write(tmp_path, "station,start,end\nrobot,2026-03-27T06:00:00+01:00,2026-03-27T06:00:50+01:00\n"
                            "robot,2026-03-27T06:00:50,2026-03-27T06:01:40+01:00\n")
    with pytest.raises(TwinError, match="line 3, column start: '2026-03-27T06:00:50' has no UTC offset but line 2, "
                                        "column start does"):
        read_log(path, progress=False)


# -- 4. small ones -----------------------------------------------------------------------------

def test_a_utf8_byte_order_mark_is_stripped(tmp_path):
    log = read_log(_write(tmp_path, "\ufeffstation,start,end\nrobot,0,50\n"), progress=False)
    assert log.names == ("robot",) and log.duration.tolist() == [50.0]


def test_duplicate_completion_names_the_station_plainly(tmp_path):
    with pytest.raises(TwinError) as info:
        read_log(_write(tmp_path, "station,timestamp\nrobot,10\nhuman,12\nrobot,10\n"), progress=False)
    message = str(info.value)
    assert "line 4, column timestamp: station 'robot' completes twice at the same instant (also line 2)" in message
    assert "np.str_" not in message


def test_overlapping_cycles_of_one_station_name_both_lines(tmp_path):
    path = _write(tmp_path, "station,start,end\nrobot,0,50\nhuman,10,55\nrobot,40,90\n")
    with pytest.raises(TwinError, match="line 4, column start: station 'robot' starts a cycle 10 s before its "
                                        "previous cycle \\(line 2\\) ends"):
        read_log(path, progress=False)
    read_log(_write(tmp_path, "station,start,end\nrobot,0,50\nrobot,50,90\n", "touching.csv"), progress=False)


def test_standard_errors_from_too_few_rows_are_undefined(tmp_path, calibrated):
    cfg = _cfg()
    log = read_log(_write(tmp_path, "station,start,end,speed_factor\nrobot,0,50,1.0\nrobot,50,99,1.2\n"),
                   progress=False)
    model, base = robot_time_model(cfg)
    _, fits = calibrate(log, cfg, conditions(log, cfg), model, parse_station_map(None), base, progress=False)
    fit, spread = fits  # the time scale and the robot's cycle-to-cycle spread, both on 2 rows
    assert fit.name == "robot.time_scale" and spread.name == "robot.ct_variability"
    assert fit.n == 2 and math.isnan(fit.stderr) and spread.n == 2 and math.isnan(spread.stderr)
    assert "+- undefined" in fit.describe() and fit.to_dict()["stderr"] is None
    assert "+- 0.0100" in Fit("x", 1.0, 0.01, 5).describe()


def test_ks_distance_is_stable_under_tiny_shifts_and_symmetric():
    rng = np.random.default_rng(5)
    # Values on a millisecond grid, half-way points included: rounding to the millisecond flips them.
    a = np.round(rng.normal(45.0, 1.0, 400), 3) + 0.0005
    b = np.round(rng.normal(45.1, 1.0, 300), 3)
    b[:150] = a[:150]
    below = a - 5e-10  # just under the half-way points: a shift of 1e-9 crosses them
    for x, y in ((a, b), (b, a), (below, b), (b, below), (a, a), (np.full(10, 45.0), np.full(7, 45.0))):
        base = ks_distance(x, y)
        assert ks_distance(x + 1e-9, y) == base and ks_distance(x - 1e-9, y) == base
        assert ks_distance(y, x) == base
    assert ks_distance(a, a) == 0.0 and ks_distance(np.full(10, 45.0), np.full(7, 45.0) + 1e-9) == 0.0
    assert ks_distance(np.array([1.0, 2.0]), np.array([3.0, 4.0])) == 1.0


# -- 5. one stoppage threshold -----------------------------------------------------------------

def test_one_stoppage_threshold_for_real_and_twin_gaps(monkeypatch, tmp_path):
    assert compare.stoppage_threshold is logs.stoppage_threshold
    assert "5.0 *" not in inspect.getsource(compare) and "stoppage_threshold(g)" in inspect.getsource(compare)
    assert stoppage_threshold(np.array([1.0, 2.0, 3.0])) == 10.0 and stoppage_threshold(np.array([])) == math.inf
    monkeypatch.setattr(logs, "STOPPAGE_FACTOR", 2.0)
    log = read_log(_write(tmp_path, "station,timestamp\nrobot,0\nrobot,10\nrobot,20\nrobot,45\n"), progress=False)
    assert log.stoppages == {"robot": 1}


# -- 6. large logs -----------------------------------------------------------------------------

def _reference_read(path):
    """The old reader's plain parse (whole file in memory), for naive timestamps."""
    rows = list(csv.reader(Path(path).read_text().splitlines()))
    header = [{"t_start_s": "start", "t_end_s": "end"}.get(c, c) for c in rows[0]]
    idx = {c: i for i, c in enumerate(header)}

    def t(text):
        try:
            return float(text)
        except ValueError:
            return (datetime.fromisoformat(text) - datetime(1970, 1, 1)).total_seconds()

    start = np.array([t(r[idx["start"]]) for r in rows[1:]])
    end = np.array([t(r[idx["end"]]) for r in rows[1:]])
    station = np.array([r[idx["station"]] for r in rows[1:]])
    if "idle_before_s" in idx:
        end -= np.array([float(r[idx["idle_before_s"]]) if s == "robot" else 0.0 for r, s in zip(rows[1:], station)])
    op = np.array([int(r[idx["operator"]]) if r[idx["operator"]] else -1 for r in rows[1:]])
    sf = np.array([float(r[idx["speed_factor"]]) if r[idx["speed_factor"]] else -1.0 for r in rows[1:]])
    return station, start, end, op, sf


@pytest.mark.parametrize("iso", [False, True])
def test_the_streaming_reader_gives_the_old_readers_columns(tmp_path, calibrated, iso):
    cfg = _cfg()
    # One day of the twin: with ISO timestamps, Monday 2026-03-02 from 06:00.
    path = _iso_trace(tmp_path, calibrated, cfg, days=1)[0] if iso else _trace(tmp_path, calibrated, cfg, days=1)[0]
    station, start, end, op, sf = _reference_read(path)
    log = read_log(path, progress=False)
    epoch = (datetime(2026, 3, 2, 6) - datetime(1970, 1, 1)).total_seconds() if iso else 0.0
    assert log.rows_read == len(station) and log.epoch == epoch and log.iso == iso
    assert log.station.tolist() == station.tolist()
    np.testing.assert_allclose(log.start, start - epoch, atol=1e-6)
    np.testing.assert_allclose(log.end, end - epoch, atol=1e-6)
    assert log.operator.tolist() == op.tolist() and log.speed_factor.tolist() == sf.tolist()
    assert log.codes.dtype == np.int16 and log.weekday.dtype == np.int8 and log.shift.dtype == np.int8
    assert log.start.dtype == np.float64 and log.operator.dtype == np.int32


def test_the_reader_streams_the_file(monkeypatch, tmp_path):
    src = inspect.getsource(logs)
    assert "read_text" not in src and "splitlines" not in src
    # The sources read the rows as a stream; only a CSV file's first SNIFF_BYTES are read whole (to sniff).
    src = inspect.getsource(sources)
    assert "read_text" not in src and "readlines" not in src and "fetchall" not in src
    # Every read is bounded: a CSV's first SNIFF_BYTES, a SQLite file's 20-byte header (its journal mode),
    # a plain CSV's blocks of _PLAIN_BLOCK_BYTES (its fast path).
    reads = re.findall(r"\.read\(([^)]*)\)", src)
    assert "f.read(SNIFF_BYTES)" in src and all(a in ("SNIFF_BYTES", "_PLAIN_BLOCK_BYTES") or a.isdigit()
                                                for a in reads), reads
    assert sources._PLAIN_BLOCK_BYTES <= 16 << 20


# -- 7. progress -------------------------------------------------------------------------------

class _Recorder:
    def __init__(self):
        self.calls, self.updates = [], 0

    def __call__(self, total, desc, unit="it", progress=True, initial=0):
        self.calls.append((desc, unit, progress, total, initial))
        recorder = self

        class Bar:
            def update(self, n=1):
                recorder.updates += n

            def close(self):
                pass

        return Bar()


def test_reading_and_validating_a_large_log_show_progress(monkeypatch, tmp_path, calibrated):
    cfg = _cfg()
    path, _ = _trace(tmp_path, calibrated, cfg, days=1)
    rec = _Recorder()
    monkeypatch.setattr(sources, "bar", rec)
    monkeypatch.setattr(replay, "bar", rec)
    monkeypatch.setattr(sources, "LARGE_LOG_ROWS", 500)
    monkeypatch.setattr(sources, "_PROGRESS_EVERY", 250)
    monkeypatch.setattr(replay, "LARGE_LOG_ROWS", 500)
    log = read_log(path)
    assert rec.calls and rec.calls[0][:3] == ("reading trace.csv", "rows", True) and rec.updates > 0
    n = int(log.rows_of("robot").sum() + log.rows_of("human").sum())
    rec.calls.clear()
    _validate(path, cfg)
    assert rec.calls[-1][:4] == ("validating", "rows", False, n)  # progress=False reaches the bar
    rec.calls.clear()
    from twin.robot.backends import CalibratedBackend

    model, base = robot_time_model(cfg)
    validate(log, cfg, CalibratedBackend(cfg, table=model.table), model, parse_station_map(None), 0.05)
    assert rec.calls[-1][:4] == ("validating", "rows", True, n)
    rec.calls.clear()
    calibrate(log, cfg, conditions(log, cfg), model, parse_station_map(None), base)
    assert rec.calls[-1][:3] == ("calibrating", "rows", True)


# -- 8. the README's completions example -------------------------------------------------------

def _readme_block(after: str) -> str:
    """The first fenced block in the README after the line starting with ``after``."""
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    rest = text[text.index(after):]
    start = rest.index("```\n") + 4
    return rest[start:rest.index("```", start)]


README_COMPLETIONS = _readme_block("**(b) completions**")


def test_the_corrected_readme_completions_example_validates(tmp_path):
    # The operator takes each product as the robot delivers it and needs 44 s, so the human's
    # completions follow the robot's pace; the gaps include the starved time.
    cfg = _cfg()
    result = _validate(_write(tmp_path, README_COMPLETIONS), cfg)
    assert result["pass"] and result["format"] == "completions"
    assert {k: s["n"] for k, s in result["stations"].items()} == {"robot": 3, "human": 2}
    # The real rate over the time the log observed the human: 2 gaps from 93.97 s to 193.91 s.
    takt = result["takt"]
    assert takt["real_throughput_per_h"] == pytest.approx(2 * 3600 / (193.91 - 93.97))
    # The twin's over the same window of its run: within one product of it.
    assert abs(takt["twin_throughput_per_h"] - takt["real_throughput_per_h"]) * takt["real_observed_h"] <= 1.0 + 1e-9


# -- 9. QA round: encodings, calendar columns, offsets, completion order, stoppages, station map --

def _one_line_error(fn, match):
    with pytest.raises(TwinError, match=match) as info:
        fn()
    assert "\n" not in str(info.value)
    return str(info.value)


SIX_ROWS = "station,start,end\n" + "".join(f"robot,{50 * k},{50 * k + 50}\n" for k in range(5))


def test_a_latin1_byte_is_reported_at_its_line_and_column(tmp_path):
    # Line 7, in the end column: "robot,250,3é0" is not UTF-8 (é as one Latin-1 byte).
    path = _write(tmp_path, SIX_ROWS + "robot,250,3\xe90\n", encoding="latin-1")
    message = _one_line_error(lambda: read_log(path, progress=False),
                              r"line 7, column end, character 12: byte 0xe9 \('é' in Latin-1\) is not UTF-8 text")
    assert message.startswith(f"log {path} ")
    # Old Mac (\r) and Windows (\r\n) line ends count as the csv reader counts them; a BOM is no character.
    cr = tmp_path / "cr.csv"
    cr.write_bytes(b"\xef\xbb\xbfstation,start,end\r\nrobot,0,50\rrobot,50,100\r\nrob\xffot,100,150\n")
    _one_line_error(lambda: read_log(cr, progress=False), r"line 4, column station, character 4: byte 0xff")
    header = tmp_path / "header.csv"
    header.write_bytes(b"\xef\xbb\xbfstation,st\xe4rt,end\nrobot,0,50\n")
    _one_line_error(lambda: read_log(header, progress=False), r"line 1, character 11: byte 0xe4")


def test_a_bad_byte_far_into_a_large_log_is_found_at_its_line(tmp_path):
    rows = "".join(f"robot,{50 * k},{50 * k + 50}\n" for k in range(5000))  # ~70 kB, many decoder blocks
    path = tmp_path / "big.csv"
    path.write_bytes(("station,start,end\n" + rows).encode() + b"robot,250000,250050,\x93x\x94\n")
    _one_line_error(lambda: read_log(path, progress=False), r"line 5002, column 4 \(past the header's 3\), "
                                                          r"character 21: byte 0x93 is not UTF-8")


def test_a_utf16_file_is_read_by_its_byte_order_mark_and_named_without_one(tmp_path):
    # With its byte order mark (as Excel's "Unicode text" writes it) a UTF-16 file reads as UTF-8 does.
    path = _write(tmp_path, "station,start,end\nrobot,0,50\n", encoding="utf-16")
    log = read_log(path, progress=False)
    assert log.names == ("robot",) and log.duration.tolist() == [50.0]
    # Without one, its first byte is named, with the flag that reads it.
    bare = _write(tmp_path, "station,start,end\nrobot,0,50\n", name="bare.csv", encoding="utf-16-le")
    _one_line_error(lambda: read_log(bare, progress=False), r"byte 2 is 0x00: the file looks like UTF-16 without a "
                                                            r"byte order mark.*give --encoding utf-16-le")


COLUMNS_ISO = """station,start,end,operator,weekday,shift
robot,2026-03-02T06:00:00,2026-03-02T06:00:50,1,mon,am
robot,2026-03-02T06:00:50,2026-03-02T06:01:40,1,mon,am
robot,2026-03-02T06:01:40,2026-03-02T06:02:30,1,,
{row}
"""


BRIEF_CASE = """station,start,end,weekday,shift
robot,2026-02-27T22:59:00+01:00,2026-02-27T22:59:50+01:00,fri,pm
robot,2026-03-02T06:00:00+01:00,2026-03-02T06:00:50+01:00,fri,pm
"""


@pytest.mark.parametrize(
    "text, message",
    [
        # With UTC offsets the wall clock as written decides (the first row is in Friday's PM shift).
        (BRIEF_CASE, re.escape("line 3, column weekday: 'fri' but the timestamp 2026-03-02T06:00:00 is a Monday "
                               "(working day from 06:00); fix the column or the time")),
        (COLUMNS_ISO.format(row="robot,2026-03-02T06:03:00,2026-03-02T06:03:50,1,fri,pm"),
         re.escape("line 5, column weekday: 'fri' but the timestamp 2026-03-02T06:03:00 is a Monday (working day "
                   "from 06:00); fix the column or the time")),
        (COLUMNS_ISO.format(row="robot,2026-03-02T14:03:00.250,2026-03-02T14:03:50,2,mon,am"),
         re.escape("line 5, column shift: 'am' but the timestamp 2026-03-02T14:03:00.250 is in the midday shift "
                   "(am 06:00-14:00, midday 14:00-22:00, pm 22:00-06:00); fix the column or the time")),
        (COLUMNS_ISO.format(row="robot,2026-03-03T03:00:00,2026-03-03T03:00:50,3,tue,pm"),
         re.escape("line 5, column weekday: 'tue' but the timestamp 2026-03-03T03:00:00 is in Monday's working day "
                   "(from 06:00 on 2026-03-02)")),
    ],
    ids=["offsets", "weekday", "shift", "night"],
)
def test_weekday_and_shift_cells_must_agree_with_an_iso_timestamp(tmp_path, text, message):
    log = read_log(_write(tmp_path, text), progress=False)
    _one_line_error(lambda: conditions(log, _cfg()), message)


def test_a_contradicting_cell_fails_validate_and_calibrate_with_exit_2(tmp_path):
    path = _write(tmp_path, COLUMNS_ISO.format(row="human,2026-03-02T06:02:30,2026-03-02T06:03:14,1,fri,am"))
    for command in (["validate"], ["calibrate", "--out", str(tmp_path / "f.toml")]):
        proc = run_twin(*command, "--config", str(ROBOT_ALONE), "--log", str(path))
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.startswith("twin: error: log ") and proc.stderr.count("\n") == 1
        assert "line 5, column weekday: 'fri' but the timestamp 2026-03-02T06:02:30 is a Monday" in proc.stderr


def test_cells_agreeing_with_the_timestamp_or_rounded_across_a_boundary_are_accepted(tmp_path):
    # A start at 13:59:59.6 written as 14:00:00 (rounded) still belongs to the AM shift's cycle.
    path = _write(tmp_path, COLUMNS_ISO.format(row="robot,2026-03-02T14:00:00.400,2026-03-02T14:00:50,1,mon,am")
                  + "robot,2026-03-02T14:00:50,2026-03-02T14:01:40,2,Monday,MIDDAY\n"
                    "robot,2026-03-03T05:59:59.500,2026-03-03T06:00:49,3,tue,am\n")
    c = conditions(read_log(path, progress=False), _cfg())
    assert c.weekday.tolist() == [0, 0, 0, 0, 0, 1] and c.shift.tolist() == [0, 0, 0, 0, 1, 0]
    assert any("weekday: 1 empty cells" in f for f in c.fallbacks)


def test_a_seconds_log_keeps_its_weekday_and_shift_cells(tmp_path):
    # On the twin's clock the cells are the only source of the calendar (its first weekday is the config's).
    path = _write(tmp_path, "station,start,end,weekday,shift\nrobot,0,50,fri,pm\nrobot,50,100,wed,midday\n")
    c = conditions(read_log(path, progress=False), _cfg())
    assert c.weekday.tolist() == [4, 2] and c.shift.tolist() == [2, 1]


@pytest.mark.parametrize("offset, ok", [("+15:00", False), ("-12:30", False), ("+14:30", False), ("-13:00", False),
                                        ("+14:00", True), ("-12:00", True), ("+05:45", True), ("Z", True)])
def test_utc_offsets_must_be_those_of_real_time_zones(tmp_path, offset, ok):
    path = _write(tmp_path, f"station,start,end\nrobot,2026-03-02T06:00:00,2026-03-02T06:00:50\n"
                            f"robot,2026-03-02T06:00:50{offset},2026-03-02T06:01:40{offset}\n".replace(
                                "T06:00:00,2026-03-02T06:00:50\n", f"T06:00:00{offset},2026-03-02T06:00:50{offset}\n"))
    if ok:
        assert read_log(path, progress=False).duration.tolist() == [50.0, 50.0]
    else:
        _one_line_error(lambda: read_log(path, progress=False),
                        f"line 2, column start: '2026-03-02T06:00:00\\{offset}': the UTC offset \\{offset} is out of "
                        "range -12:00 .. \\+14:00")


@pytest.mark.parametrize(
    "text, message",
    [
        ("station,timestamp\nrobot,50\nhuman,60\nrobot,10\n",
         (r"line 4, column timestamp: station 'robot' completes at 10 s, 40 s before its previous completion at "
          r"50 s \(line 2\); a part counter's completions of one station come in time order")),
        ("station,timestamp\nrobot,10\nrobot,50\nrobot,60\nrobot,40\nrobot,30\n",
         r"line 5, column timestamp: station 'robot' completes at 40 s, 20 s before .* at 60 s \(line 4\)"),
        ("station,timestamp\nrobot,2026-03-02T06:00:50+01:00\nrobot,2026-03-02T06:00:10+01:00\n",
         (r"line 3, .* completes at 2026-03-02T06:00:10\+01:00, 40 s before its previous completion at "
          r"2026-03-02T06:00:50\+01:00 \(line 2\)")),
        ("station,timestamp\nrobot,2026-03-02T06:00:50\nrobot,2026-03-02T06:00:10.5\n",
         (r"line 3, .* completes at 2026-03-02T06:00:10.500, 39.5 s before .*fix the time; if the clock was set "
          r"back \(daylight saving\), give the timestamps UTC offsets")),
    ],
)
def test_a_completion_before_the_previous_one_of_its_station_names_both_lines(tmp_path, text, message):
    _one_line_error(lambda: read_log(_write(tmp_path, text), progress=False), message)


def test_completions_in_order_per_station_stay_valid(tmp_path):
    # Stations need not be interleaved in time order: each station's own completions are.
    log = read_log(_write(tmp_path, "station,timestamp\nrobot,50\nrobot,100\nrobot,150\nhuman,94\nhuman,144\n"),
                   progress=False)
    assert log.counts() == {"robot": 2, "human": 1}
    # Real instants decide with offsets: the wall clock goes back at the autumn change, time does not.
    log = read_log(_write(tmp_path, "station,timestamp\nrobot,2026-10-25T02:59:30+02:00\n"
                                    "robot,2026-10-25T02:00:20+01:00\n", "dst.csv"), progress=False)
    assert log.duration.tolist() == [50.0]
    # Equal instants keep their own message.
    _one_line_error(lambda: read_log(_write(tmp_path, "station,timestamp\nrobot,10\nrobot,10\n", "eq.csv"),
                                     progress=False), "completes twice at the same instant")


COMPLETIONS_50S = "station,timestamp\n" + "".join(f"robot,{50 * k}\nhuman,{50 * k + 44}\n" for k in range(1, 6))


def test_a_break_threshold_that_drops_every_gap_is_named(tmp_path):
    path = _write(tmp_path, COMPLETIONS_50S)
    log = read_log(path, break_threshold_s=10.0, progress=False)
    assert log.stoppages == {"robot": 4, "human": 4} and log.break_threshold_s == 10.0
    message = _one_line_error(
        lambda: validate(log, _cfg(), None, None, parse_station_map(None), 0.05, progress=False),
        "station 'robot' \\(mapped to the twin's robot\\) has no cycles left: all 4 of its completion gaps are longer "
        "than --break-threshold 10 s and were dropped as stoppages; raise --break-threshold")
    assert "--station-map" not in message
    cfg = _cfg()
    _one_line_error(lambda: calibrate(log, cfg, conditions(log, cfg), None, parse_station_map(None), 1.0,
                                      progress=False), "all 4 of its completion gaps .* --break-threshold 10 s")
    proc = run_twin("validate", "--config", str(ROBOT_ALONE), "--log", str(path), "--break-threshold", "10")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "--break-threshold 10 s" in proc.stderr
    # A station missing for another reason still blames the map, listing the stations there are.
    _one_line_error(lambda: validate(read_log(path, progress=False), cfg, None, None,
                                     parse_station_map("robot=cell1,human=human"), 0.05, progress=False),
                    "no cycles for station 'cell1' .* its stations are human, robot; fix --station-map")


@pytest.mark.parametrize("text", ["", "  "])
def test_an_empty_station_map_is_refused(text):
    _one_line_error(lambda: parse_station_map(text),
                    f"--station-map must look like robot=NAME,human=NAME, got {text!r}")
    assert parse_station_map(None) == {"robot": "robot", "human": "human"}
