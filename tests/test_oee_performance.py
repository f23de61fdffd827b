"""OEE's performance stays <= 1: PRI is the fastest cycle the cell can make (twin.line.report.ideal_cycle_times)."""

import numpy as np
import pytest

from twin.config import PAPER_CONFIG, load_config
from twin.control import StaticController
from twin.control.registry import make_controller
from twin.line import Line, line_report
from twin.line.report import ideal_cycle_times
from twin.robot.backends import cycle_table, make_backend, motion_params

FAST = [{"id": i, "name": n, "base_ct_s": 20.0} for i, n in ((1, "a"), (2, "b"), (3, "c"))]
"""Operators twice as fast as the robot: the buffer runs empty and the feedback asks for its top speed."""


def _run(cfg, controller=None, days=2, seed=0):
    table = cycle_table(cfg)
    backend = make_backend("calibrated", cfg, table=table)
    line = Line(cfg, backend, np.random.default_rng(seed), days=days, trace=True)
    line.run(controller or make_controller("feedback", cfg, table))
    return line, line_report(line), backend


def _performances(report):
    return [s["oee"]["performance"] for d in report["days"] for s in d["shifts"]] + \
        [report["totals"]["oee"]["performance"]]


@pytest.mark.parametrize("path, robot", [(None, {}), (PAPER_CONFIG, {"speed_max": 3.0})],
                         ids=["default-window-edge", "paper-sf-3"])
def test_performance_stays_at_most_1_under_feedback_at_its_top_speed(path, robot):
    cfg = load_config(path, {"operators": FAST, "robot": robot, "safety": {"mode": "off"}})
    line, report, backend = _run(cfg)
    robot_sf = [r.speed_factor for r in line.trace if r.station == "robot"]
    assert np.median(robot_sf) == pytest.approx(min(cfg.robot.speed_max, backend.window_edge_sf), abs=0.01)
    perf = _performances(report)
    assert max(perf) <= 1.0 and min(perf) > 0.95, perf  # at the top speed, close to the ideal, never past it


def test_scrapped_cycles_count_at_their_own_ideal_so_a_line_of_rejects_stays_below_1():
    # SF 2.0 is past the default process window's edge: every product is scrapped before the cure, in a
    # cycle far shorter than a good one. Counted at a good product's PRI (the old definition) this line's
    # performance was 2.4.
    cfg = load_config(None, {"safety": {"mode": "off"}})
    line, report, backend = _run(cfg, StaticController(2.0), days=1)
    t = report["totals"]
    assert t["scrapped"] > 1000 and t["good_products"] == 0
    old = backend.expected_cycle_time(min(cfg.robot.speed_max, backend.window_edge_sf)) * t["scrapped"] / (
        3 * cfg.line.shift_hours * 3600.0 - t["robot_idle_s"])
    assert old > 2.0
    assert max(_performances(report)) <= 1.0


def test_no_booked_cycle_is_faster_than_its_kinds_ideal(calibrated):
    cfg = load_config(PAPER_CONFIG)
    good, scrap = ideal_cycle_times(calibrated, motion_params(cfg).waits_s)
    table = calibrated.table
    assert good == pytest.approx(float((table.pre_s + table.place_s)[table.scrapped == 0].min()) + cfg.robot.cure_s)
    line = Line(cfg, calibrated, np.random.default_rng(1), days=1, trace=True)
    line.run(StaticController(3.0))
    ct = [r.cycle_time_s for r in line.trace if r.station == "robot" and r.product_id != ""]
    assert ct and min(ct) >= good - 1e-9
    default = load_config(None, {"safety": {"mode": "off"}})
    good_d, scrap_d = ideal_cycle_times(make_backend("calibrated", default), motion_params(default).waits_s)
    assert 0 < scrap_d < good_d < 50.0
