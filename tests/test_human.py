"""Eq. 4, the fatigue models and the calendar."""

import numpy as np
import pytest

from twin.config import load_config
from twin.human.calendar import Calendar, rotate_order
from twin.human.station import HumanStation, eq4_cycle_time

# Table 2 of the paper, as docs/paper.md gives it: base, fatigue at shift end,
# shift modifiers (AM, midday, PM), weekday modifiers (Mon..Fri).
TABLE2 = {
    1: (40.0, 1.2, (1.1, 1.0, 0.9), (1.0, 1.0, 1.0, 1.0, 1.0)),
    2: (45.0, 1.0, (1.0, 1.0, 1.0), (1.0, 1.0, 1.0, 1.0, 1.0)),
    3: (50.0, 1.1, (1.1, 1.0, 0.9), (1.1, 1.05, 1.0, 0.95, 1.0)),
}


@pytest.mark.parametrize("operator", [1, 2, 3])
@pytest.mark.parametrize("weekday", range(5))
@pytest.mark.parametrize("shift", range(3))
def test_eq4_at_shift_start_and_end_for_every_operator_weekday_and_shift(operator, weekday, shift):
    cfg = load_config()
    base, fatigue_end, sm, wm = TABLE2[operator]
    station = HumanStation(cfg)
    calendar = Calendar(cfg.line)
    # Find a shift on this weekday with this shift index, staffed by any operator,
    # and evaluate this operator's eq. 4 there.
    slot = next(calendar.shift(i) for i in range(15 * 3) if calendar.shift(i).weekday == weekday
                and calendar.shift(i).shift == shift)
    op = cfg.operator(operator)
    start = station.fatigue_modifier(op, slot, slot.start_s)
    end = station.fatigue_modifier(op, slot, slot.end_s)
    assert eq4_cycle_time(op, weekday, shift, start) == pytest.approx(base * wm[weekday] * sm[shift])
    assert eq4_cycle_time(op, weekday, shift, end) == pytest.approx(base * wm[weekday] * sm[shift] * fatigue_end)
    mid = station.fatigue_modifier(op, slot, 0.5 * (slot.start_s + slot.end_s))
    assert mid == pytest.approx(1.0 + 0.5 * (fatigue_end - 1.0))


def test_shift_order_rotates_weekly_and_days_continue_the_calendar():
    cfg = load_config(overrides={"line": {"start_weekday": "thu"}})
    calendar = Calendar(cfg.line)
    days = [calendar.shift(3 * d) for d in range(8)]
    assert [d.weekday_name for d in days] == ["thu", "fri", "mon", "tue", "wed", "thu", "fri", "mon"]
    assert [d.shift_order for d in days] == ["123", "123", "231", "231", "231", "231", "231", "312"]
    assert [calendar.shift(3 * 2 + k).operator_id for k in range(3)] == [2, 3, 1]
    assert rotate_order("123", 3) == "123"
    assert calendar.at(8 * 3600.0 - 1e-6).shift_name == "am"
    assert calendar.at(8 * 3600.0).shift_name == "midday"


def test_recovery_fatigue_builds_with_work_and_recovers_while_starved():
    cfg = load_config(overrides={"human": {"fatigue_model": "recovery"}})
    calendar = Calendar(cfg.line)
    slot = calendar.shift(0)  # operator 1, fatigue_end 1.2
    rng = np.random.default_rng(0)

    def run(gap_s):
        station = HumanStation(cfg)
        t, cts = 0.0, []
        while t < slot.end_s - 200:
            _, ct = station.start_cycle(slot, t, rng)
            cts.append(ct)
            t += ct + gap_s
        return cts

    busy, rested = run(0.0), run(30.0)
    # No waiting at all: the operator ends the shift at the table's fatigue (1.2 x 1.1 x 40).
    assert busy[0] == pytest.approx(44.0)
    assert busy[-1] == pytest.approx(44.0 * 1.2, rel=0.01)
    # Starved 30 s before each product, the operator recovers and ends fresher.
    assert rested[-1] < busy[-1] - 1.0
    assert all(a <= b + 1e-9 for a, b in zip(busy, busy[1:]))


def test_variability_is_off_by_default_and_seeded_when_on():
    cfg = load_config()
    slot = Calendar(cfg.line).shift(0)
    a = HumanStation(cfg).start_cycle(slot, 100.0, np.random.default_rng(1))[1]
    b = HumanStation(cfg).start_cycle(slot, 100.0, np.random.default_rng(2))[1]
    assert a == b
    noisy = load_config(overrides={"human": {"variability_cv": 0.1}})
    draws = [HumanStation(noisy).start_cycle(slot, 0.0, np.random.default_rng(s))[1] for s in range(2000)]
    assert np.mean(draws) == pytest.approx(44.0, rel=0.01)
    assert np.std(draws) / np.mean(draws) == pytest.approx(0.1, rel=0.1)
    again = [HumanStation(noisy).start_cycle(slot, 0.0, np.random.default_rng(s))[1] for s in range(5)]
    assert again == draws[:5]
