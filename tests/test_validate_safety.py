"""Validation with the safety function on: the replay includes the arm's SSM slowdowns and the
operator's waits for the arm, looked up from the log's own timelines."""

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

from twin.config import DEFAULT_CONFIG, PAPER_CONFIG, load_config
from twin.control import StaticController
from twin.line import Line
from twin.line.sim import write_trace
from twin.robot.backends import CalibratedBackend
from twin.robot.slowdown import SlowdownTable
from twin.validate import parse_station_map, robot_time_model
from twin.validate.compare import validate
from twin.validate.logs import read_log

from helpers import run_twin

CONFIGS = Path(DEFAULT_CONFIG).parent
RECOVERY = {"human": {"fatigue_model": "recovery"}}


def _own_trace(path, cfg, backend, days=2, seed=3):
    """The twin's own trace of ``days`` days under ``cfg`` with ``backend``, written as ``twin simulate --trace`` does."""
    line = Line(cfg, backend, np.random.default_rng(seed), days=days)
    line.run(StaticController(cfg.robot.initial_speed))
    write_trace(path, line.trace)
    return path


def _validate(path, cfg, seed=1):
    model, _ = robot_time_model(cfg)
    log = read_log(path, day_start_hour=cfg.line.day_start_hour)
    return validate(log, cfg, CalibratedBackend(cfg, table=model.table, slowdown=model.slowdown), model,
                    parse_station_map(None), 0.05, seed=seed, progress=False)[0]


@pytest.mark.parametrize("name, overrides", [("default", None), ("paper", None), ("realistic", None),
                                             ("default", RECOVERY)], ids=["default", "paper", "realistic", "recovery"])
def test_the_twins_own_trace_validates_with_the_safety_function_on(tmp_path, name, overrides):
    cfg = load_config(CONFIGS / f"{name}.toml", overrides=overrides)
    path = _own_trace(tmp_path / "own.csv", cfg, CalibratedBackend(cfg))
    result = _validate(path, cfg)
    for station, s in result["stations"].items():
        assert abs(s["bias_pct"]) < 0.5, (station, s["bias_pct"])
    safety = result["safety"]
    if cfg.safety.mode == "off":
        assert not safety["replayed"]
    else:
        # Without the replay the arm's and the operator's seconds lost to each other were the bias
        # (default, 2026-12-17: robot -2.13%, human -3.50%): they are a second or more a cycle.
        # Since the cited SSM (2026-12-25) the arm stops 0.356 m from the operator, beyond the 0.1 m at
        # which the operator gives way, so the operator's waits are rare (0 on these days).
        assert safety["replayed"] and safety["robot_lost_s_mean"] > 0.5 and safety["human_wait_s_mean"] >= 0.0
        assert safety["note"] is None


class _SlowerTable:
    """The calibrated table of a robot whose moves take the time scale of ``model`` (a
    :class:`RobotTimeModel` of another scale): each draw's phases as the model times them
    (below the joint limits every move scales, the dwells and the cure do not)."""

    def __init__(self, model):
        self.model, self.table = model, model.table

    def sample(self, sf, rng):
        s = self.table.sample(sf, rng)
        pre, _, place, _, _ = self.model._phases(s)
        return s._replace(pre_s=pre, place_s=place)

    def mean_cycle_time(self, sf, cure_s):
        c0, c1 = self.model.time_terms(np.array([sf]))
        return float(c0[0] + self.model.ratio * c1[0])

    @property
    def window_edge_sf(self):
        return self.table.window_edge_sf


SLOWER = 1.12
"""The slower robot's time scale over the default's."""


def test_calibration_recovers_a_slower_robot_beside_its_operator_and_then_validates(tmp_path, monkeypatch):
    def no_sweep(*args, **kwargs):
        raise AssertionError("a validation swept a slowdown table")

    monkeypatch.setattr(SlowdownTable, "build", classmethod(no_sweep))
    cfg = load_config(DEFAULT_CONFIG)
    true_scale = cfg.robot.time_scale * SLOWER
    slow_cfg = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, time_scale=true_scale))
    slow, _ = robot_time_model(slow_cfg)  # the default table and slowdown read for SLOWER x the scale
    assert slow.slowdown is not None and slow.slowdown.ratio == pytest.approx(SLOWER)
    backend = CalibratedBackend(slow_cfg, table=_SlowerTable(slow), slowdown=slow.slowdown)
    path = _own_trace(tmp_path / "slow.csv", slow_cfg, backend)
    robot = _validate(path, cfg)["stations"]["robot"]
    # The moves take 12% longer, the cure and the dwells do not: the robot alone, about 8% longer.
    # Beside the operator a slower arm is also slowed less by SSM (it needs less separation), so
    # the bias measured is below the moves' own (at 1.08 x: -4.2% against -5.5%, 2026-12-25).
    c0, c1 = (float(c[0]) for c in slow.time_terms(np.array([cfg.robot.initial_speed])))
    true_bias = ((c0 + c1) / (c0 + SLOWER * c1) - 1.0) * 100.0
    assert true_bias < -7.0
    assert not robot["pass"] and true_bias - 0.5 < robot["bias_pct"] < true_bias * 0.6
    out = tmp_path / "fitted.toml"
    t0 = time.monotonic()
    # _SlowerTable scales the moves' times, not their energy, so the log's energy is no robot's: the
    # energy fit is left out (at 1.12 x it gives a negative drive efficiency and stops, as it should).
    proc = run_twin("calibrate", "--log", str(path), "--ignore-columns", "energy_j", "--out", str(out), check=True)
    assert "robot.time_scale" in proc.stdout
    fitted = load_config(out)
    assert fitted.robot.time_scale == pytest.approx(true_scale, rel=0.01)
    proc = run_twin("validate", "--log", str(path), "--ignore-columns", "energy_j", "--config", str(out), "--json")
    assert time.monotonic() - t0 < 60.0
    import json

    result = json.loads(proc.stdout)
    assert proc.returncode == 0 and result["pass"]
    for station, s in result["stations"].items():
        assert abs(s["bias_pct"]) < 0.5, (station, s["bias_pct"])
    assert result["safety"]["replayed"] and result["safety"]["table_time_scale_ratio"] == pytest.approx(SLOWER, rel=0.01)


def test_without_a_slowdown_table_on_disk_validation_says_what_it_leaves_out_and_never_sweeps(tmp_path, monkeypatch):
    def no_sweep(*args, **kwargs):
        raise AssertionError("a validation swept a slowdown table")

    monkeypatch.setattr(SlowdownTable, "build", classmethod(no_sweep))
    monkeypatch.setenv("TWIN_CACHE_DIR", str(tmp_path / "cache"))
    paper = load_config(PAPER_CONFIG)
    path = _own_trace(tmp_path / "own.csv", paper, CalibratedBackend(paper), days=1)
    cfg = load_config(DEFAULT_CONFIG, overrides={"safety": {"reaction_time_s": 0.2}})  # a key with no table
    model, _ = robot_time_model(cfg)
    assert model.slowdown is None
    log = read_log(path, day_start_hour=cfg.line.day_start_hour)
    paper_backend = CalibratedBackend(paper, table=model.table)
    result = validate(log, cfg, paper_backend, model, parse_station_map(None), 0.05, progress=False)[0]
    assert not result["safety"]["replayed"]
    assert any("leaves out the arm's slowdowns" in f for f in result["fallbacks"])
