"""Every reward (penalty, weighted, scaled, cost) on every shipped scenario ranks a day with more
good products, less idle and less scrap higher: constructed days that differ in one of those
alone, random pairs of days of which one is better in some of them and worse in none, and real
days of the line at fixed speeds. (Before R was paid only for unscrapped cycles, a day of scrap
out-scored a good day under penalty, weighted and scaled.)"""

import dataclasses
import zlib

import numpy as np
import pytest

from twin.config import CONFIGS, load_config
from twin.control.base import Observation
from twin.env.mdp import reward_of
from twin.line.sim import CycleOutcome, Line
from twin.robot.backends import CalibratedBackend, cycle_table

REWARDS = ("penalty", "weighted", "scaled", "cost")
SCENARIOS = ("default.toml", "paper.toml", "realistic.toml", "realistic_learner.toml")


def _cfg(scenario: str, reward: str):
    cfg = load_config(CONFIGS / scenario)
    return dataclasses.replace(cfg, rl=dataclasses.replace(cfg.rl, reward=reward, w_target=0.25))


def _seen(tct: float, cct: float) -> Observation:
    return Observation(ct=50.0, tct=tct, cct=cct, it=0.0, cit=0.0, sf=1.0, bc=3, shift_progress=0.5, weekday=0,
                       shift=0, t=0.0)


def _cycle(ct=50.0, it=0.0, cit=0.0, scrapped=False, energy_j=3600.0, tct=50.0, cct=50.0):
    outcome = CycleOutcome(ct, it, cit, not scrapped, scrapped, 0.0, energy_j, ("bead_thin",) if scrapped else ())
    return _seen(tct, cct), outcome


def _score(cfg, day) -> float:
    return sum(reward_of(cfg, seen, outcome) for seen, outcome in day)


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("reward", REWARDS)
def test_days_that_differ_in_one_respect_rank_as_they_should(scenario, reward) -> None:
    cfg = _cfg(scenario, reward)
    day = [_cycle(ct=48.0 + k % 5, cit=2.0 * (k % 3), tct=49.0, cct=51.0) for k in range(40)]
    more_good = day + [_cycle(tct=50.0, cct=50.0)]  # one more good product, on pace, no idle
    more_idle = [(s, dataclasses.replace(o, it=o.it + 30.0)) for s, o in day]
    more_human_idle = [(s, dataclasses.replace(o, cit=o.cit + 30.0)) for s, o in day]
    scrapped = [(s, dataclasses.replace(o, delivered=False, scrapped=True, defects=("bead_thin",)))
                if k % 4 == 0 else (s, o) for k, (s, o) in enumerate(day)]  # the same cycles, a quarter scrapped
    more_scrap = day + [_cycle(ct=30.0, scrapped=True)]  # the same good products and idle, one scrapped cycle more
    base = _score(cfg, day)
    assert _score(cfg, more_good) > base
    assert _score(cfg, more_idle) < base
    assert _score(cfg, more_human_idle) < base
    assert _score(cfg, scrapped) < base
    assert _score(cfg, more_scrap) < base


def _random_day(rng: np.random.Generator, n: int) -> list:
    return [_cycle(ct=rng.uniform(20, 90), it=rng.exponential(10) * (rng.random() < 0.3),
                   cit=rng.exponential(10) * (rng.random() < 0.3), scrapped=bool(rng.random() < 0.2),
                   energy_j=rng.uniform(2000, 6000), tct=rng.uniform(30, 80), cct=rng.uniform(30, 80))
            for _ in range(n)]


def _better(rng: np.random.Generator, day: list) -> list:
    """``day`` made better in at least one respect and worse in none: scrapped cycles made good
    (the same cycle), idle cut, scrapped cycles dropped, good on-pace cycles added."""
    out, changed = [], False
    for seen, o in day:
        roll = rng.random()
        if o.scrapped and roll < 0.3:
            o, changed = dataclasses.replace(o, delivered=True, scrapped=False, defects=()), True
        elif o.scrapped and roll < 0.5:
            changed = True
            continue  # the scrapped cycle is not made at all
        elif (o.it or o.cit) and roll < 0.7:
            o, changed = dataclasses.replace(o, it=o.it * rng.uniform(0, 0.9), cit=o.cit * rng.uniform(0, 0.9)), True
        out.append((seen, o))
    for _ in range(int(rng.integers(0, 4))):
        out.append(_cycle(tct=50.0, cct=50.0))
        changed = True
    if not changed:
        out.append(_cycle(tct=50.0, cct=50.0))
    return out


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("reward", REWARDS)
def test_random_pairs_of_days_rank_the_better_day_higher(scenario, reward) -> None:
    cfg = _cfg(scenario, reward)
    rng = np.random.default_rng(zlib.crc32(f"{scenario} {reward}".encode()))
    for _ in range(200):
        day = _random_day(rng, int(rng.integers(1, 60)))
        assert _score(cfg, _better(rng, day)) > _score(cfg, day)


@pytest.mark.parametrize("scenario", ("default.toml", "realistic.toml"))
def test_real_days_of_scrap_score_below_real_days_of_good_products(scenario) -> None:
    base = load_config(CONFIGS / scenario)
    table = cycle_table(base)
    days = {}
    for sf in (0.8, 1.0, 1.2, 1.5):  # 1.5 is past the process window's edge: every product scrapped
        line = Line(base, CalibratedBackend(base, table=table), np.random.default_rng(0), days=1, trace=False)
        outcomes = []
        while not line.done:
            seen = line.observe()
            outcomes.append((seen, line.step(sf)))
        idle = sum(s.robot_idle_s + s.human_idle_s for s in line.shifts.values())
        days[sf] = (line.counters.delivered, idle, line.counters.scrapped, outcomes)
    assert days[1.5][0] == 0 and days[1.5][2] > 3000 and days[1.0][2] == 0
    for reward in REWARDS:
        cfg = dataclasses.replace(base, rl=dataclasses.replace(base.rl, reward=reward))
        score = {sf: _score(cfg, d[3]) for sf, d in days.items()}
        for a, (good_a, idle_a, scrap_a, _) in days.items():
            for b, (good_b, idle_b, scrap_b, _) in days.items():
                if good_a >= good_b and idle_a <= idle_b and scrap_a <= scrap_b and (good_a, idle_a) != (good_b, idle_b):
                    assert score[a] > score[b], (reward, a, b)
        assert score[1.5] < min(score[0.8], score[1.0], score[1.2]), reward
