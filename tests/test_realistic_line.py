"""A realistic day: scheduled breaks take the operator away while the robot works
on, upstream stoppages starve the robot; twin/configs/realistic.toml holds both, with a
varying operator and SSM. Without them a run draws and behaves exactly as before."""

import numpy as np
import pytest

from test_line import FixedBackend, _check_invariants, _hand_config
from twin.config import REALISTIC_CONFIG, load_config
from twin.control import StaticController
from twin.errors import TwinError
from twin.line import Line
from twin.line.report import line_report


def _with(cfg, **line):
    import dataclasses

    return dataclasses.replace(cfg, line=dataclasses.replace(cfg.line, **line))


def test_a_break_due_while_the_operator_works_starts_when_the_piece_is_done() -> None:
    """Robot 40 s, human 100 s, buffer 2, 120 s shifts, a 30 s break 60 s into each shift."""
    cfg = _with(_hand_config(), break_starts_h=(60 / 3600,), break_minutes=(0.5,))
    line = Line(cfg, FixedBackend(30.0, 10.0), np.random.default_rng(0), events=True, on_event=_check_invariants)
    line.run(StaticController())
    human = [(t, what) for t, station, what in line.events if station == "human"]
    # first piece 40 -> 140; the break due at 60 is taken 140 -> 170; next take at 170
    assert human[:3] == [(40, "take"), (140, "done"), (170, "take")]
    # the second shift's break, due at 180 while busy (170 -> 270), runs 270 -> 300, when the
    # third shift's (due at 240 + 60 = 300) follows at once: 300 -> 330
    assert human[3:5] == [(270, "done"), (330, "take")]
    t = line_report(line)["totals"]
    assert t["human_break_s"] == 3 * 30.0  # one per shift, three shifts
    assert t["human_idle_s"] == 40.0  # starved only before the first product; breaks are not idle
    robot = [(t0, what) for t0, station, what in line.events if station == "robot"]
    assert (150, "blocked") in robot  # the robot worked on and filled the buffer during the break


def test_no_take_falls_in_a_break_and_every_break_is_taken_on_a_real_day() -> None:
    from twin.robot.backends import CalibratedBackend

    cfg = load_config(REALISTIC_CONFIG, {"safety": {"mode": "off"}})
    line = Line(cfg, CalibratedBackend(cfg), np.random.default_rng(3), days=1, events=True,
                on_event=_check_invariants)
    line.run(StaticController())
    takes = [t for t, station, what in line.events if station == "human" and what == "take"]
    breaks = line.breaks
    assert len(breaks) == 3 * 3
    for start, length in breaks:
        assert not [t for t in takes if start + 1e-6 < t < start + length - 1e-6]
    t = line_report(line)["totals"]
    assert t["human_break_s"] == pytest.approx(3 * (10 + 30 + 10) * 60.0)
    # the robot starts no cycle inside a stoppage, and waited out the ones it met
    starts = [t0 for t0, station, what in line.events if station == "robot" and what == "start"]
    stops = line._stoppages
    assert stops and not [t0 for t0 in starts for a, b in stops if a + 1e-6 < t0 < b - 1e-6]
    assert 0 < t["robot_starved_s"] <= sum(b - a for a, b in stops)
    assert t["robot_idle_s"] >= t["robot_starved_s"]


def test_without_breaks_or_stoppages_a_run_draws_as_before(calibrated) -> None:
    from twin.config import PAPER_CONFIG

    cfg = load_config(PAPER_CONFIG)
    a = Line(cfg, calibrated, np.random.default_rng(5), days=1)
    a.run(StaticController())
    assert a._stoppages == [] and a.breaks == []
    assert line_report(a)["totals"]["robot_starved_s"] == 0.0 == line_report(a)["totals"]["human_break_s"]


@pytest.mark.parametrize("line, message", [
    ({"break_starts_h": [2.0], "break_minutes": []}, "has 0 entries for 1 line.break_starts_h"),
    ({"break_starts_h": [4.0, 2.0], "break_minutes": [10.0, 10.0]}, "starts before the break before it ends"),
    ({"break_starts_h": [7.9], "break_minutes": [30.0]}, "ends after the 8 h shift"),
    ({"upstream_mtbf_min": 90.0}, "must both be above 0"),
    ({"break_minutes": [-1.0], "break_starts_h": [1.0]}, "break_minutes"),
])
def test_bad_breaks_and_stoppages_are_one_line_errors(line, message) -> None:
    with pytest.raises(TwinError, match=message):
        load_config(overrides={"line": line})
