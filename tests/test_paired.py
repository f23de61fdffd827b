"""Common random numbers: each source of randomness draws from its own stream, so two policies
on one seed meet the same stoppages and the same operator; evaluation reports the paired
difference to a reference policy."""

import numpy as np
import pytest
from helpers import run_twin

from twin.config import PAPER_CONFIG, REALISTIC_CONFIG, load_config
from twin.control.registry import make_controller
from twin.experiments.evaluate import SEED_METRICS, evaluate_seeds, paired
from twin.line.sim import Line
from twin.robot.backends import CalibratedBackend, cycle_table
from twin.streams import STREAMS, source_stream


class _Recorder:
    """A generator that records every normal draw (the operator's variability)."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.rng, self.drawn = rng, []

    def normal(self, *args, **kwargs):
        value = self.rng.normal(*args, **kwargs)
        self.drawn.append(float(value))
        return value


def _run(cfg, table, spec: str, seed: int) -> tuple[Line, list[float]]:
    line = Line(cfg, CalibratedBackend(cfg, table=table), np.random.default_rng(seed), days=1, trace=False)
    recorder = _Recorder(line.human_rng)
    line.human_rng = recorder
    line.run(make_controller(spec, cfg, table))
    return line, recorder.drawn


def test_two_policies_on_one_seed_meet_the_same_stoppages_and_the_same_operator() -> None:
    cfg = load_config(REALISTIC_CONFIG)
    table = cycle_table(cfg)
    slow, slow_draws = _run(cfg, table, "static", 5)
    fast, fast_draws = _run(cfg, table, "feedback", 5)
    assert slow._stoppages and slow._stoppages == fast._stoppages  # the same stoppage times and lengths
    assert slow.breaks == fast.breaks
    n = min(len(slow_draws), len(fast_draws))
    assert n > 1000 and slow_draws[:n] == fast_draws[:n]  # the k-th take's CT multiplier, whoever paces
    assert slow.counters.finished != fast.counters.finished  # while the policies did differ
    other, other_draws = _run(cfg, table, "static", 6)
    assert other._stoppages != slow._stoppages and other_draws[:10] != slow_draws[:10]


def test_the_streams_leave_the_robots_draws_where_they_were() -> None:
    rng = np.random.default_rng(17)
    human, stoppages = source_stream(rng, "human"), source_stream(rng, "stoppages")
    assert rng.random() == np.random.default_rng(17).random()  # the run's generator is not advanced
    assert human.random() != stoppages.random()
    seq = np.random.SeedSequence(17)
    children = seq.spawn(len(STREAMS))  # they are the seed sequence's spawned children
    assert source_stream(np.random.default_rng(17), "human").random() == \
        np.random.default_rng(children[STREAMS["human"]]).random()
    assert source_stream(np.random.default_rng(17), "stoppages").random() == \
        np.random.default_rng(children[STREAMS["stoppages"]]).random()


def test_paired_differences_are_the_per_seed_differences_to_the_reference() -> None:
    assert paired([3.0, 5.0], [1.0, 2.0])["values"] == [2.0, 3.0]
    assert paired([None, 1.0], [1.0, 1.0])["mean"] is None
    cfg = load_config(PAPER_CONFIG, {"human": {"variability_cv": 0.1}, "line": {"shift_hours": 1.0}})
    result = evaluate_seeds(cfg, "calibrated", ["static"], seeds=3, weeks=1, progress=False, serial=True,
                            reference="feedback")
    assert list(result["policies"]) == ["static"] and result["reference"] == "feedback"
    both = evaluate_seeds(cfg, "calibrated", ["static", "feedback"], seeds=3, weeks=1, progress=False,
                          serial=True, reference=None)
    assert both["paired"] == {}
    for m in SEED_METRICS:
        diff = [a - b for a, b in zip(both["policies"]["static"][m]["values"],
                                      both["policies"]["feedback"][m]["values"])]
        assert result["paired"]["static"][m]["values"] == pytest.approx(diff), m


def test_pairing_narrows_the_interval_where_the_seeds_draw_stoppages() -> None:
    cfg = load_config(REALISTIC_CONFIG, {"line": {"shift_hours": 2.5, "break_starts_h": [1.0],
                                                  "break_minutes": [10.0]}})
    r = evaluate_seeds(cfg, "calibrated", ["feedback", "feedback-tuned"], seeds=3, weeks=1, progress=False,
                       serial=True)
    assert r["reference"] == "feedback-tuned"
    for m in ("cost_per_good_product", "good_products", "idle_s"):
        unpaired = r["policies"]["feedback"][m]["ci95"] + r["policies"]["feedback-tuned"][m]["ci95"]
        assert r["paired"]["feedback"][m]["ci95"] < unpaired / 5, m  # measured: 11 to 35 times narrower
    assert r["paired"]["feedback-tuned"]["good_products"]["values"] == [0, 0, 0]


@pytest.mark.ray
def test_the_table_shows_the_paired_difference_and_a_bad_reference_is_one_line() -> None:
    proc = run_twin("evaluate", "--config", PAPER_CONFIG, "--policy", "static", "--seeds", "1", "--weeks", "1",
                    "--reference", "feedback", check=True)
    assert "vs ref" in proc.stdout and "paired difference to feedback" in proc.stdout
    bad = run_twin("evaluate", "--config", PAPER_CONFIG, "--policy", "static", "--seeds", "1", "--weeks", "1",
                   "--reference", "no-such-policy")
    assert bad.returncode == 2 and bad.stderr.startswith("twin: error: policy 'no-such-policy'")
