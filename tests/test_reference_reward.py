"""A reward relative to a reference controller on the same draws (``rl.reward_reference``):
the day's sum is the learner's score less the reference's, and a learner that does what the
reference does earns nothing."""

import dataclasses

import numpy as np
import pytest

from twin.config import PAPER_CONFIG, REALISTIC_CONFIG, load_config
from twin.control.registry import make_controller
from twin.env.mdp import WorkCellMDP, reward_of
from twin.errors import TwinError
from twin.line.sim import Line
from twin.robot.backends import CalibratedBackend, cycle_table


def _score(cfg, spec: str, seed: int, episode: int) -> float:
    table = cycle_table(cfg)
    mdp = WorkCellMDP(cfg, CalibratedBackend(cfg, table=table), seed)
    day_cfg = mdp._config_for_day(episode)
    line = Line(day_cfg, CalibratedBackend(cfg, table=table), np.random.default_rng([seed, episode]), trace=False)
    controller = make_controller(spec, cfg, table)
    total = 0.0
    while not line.done:
        seen = line.observe()
        total += reward_of(cfg, seen, line.step(controller(seen)))
    return total


def test_the_days_relative_return_is_the_score_less_the_references() -> None:
    base = load_config(REALISTIC_CONFIG, {"rl": {"reward": "cost"}})
    cfg = dataclasses.replace(base, rl=dataclasses.replace(base.rl, reward_reference="feedback-tuned"))
    mdp = WorkCellMDP(cfg, CalibratedBackend(cfg), seed=4)
    plain = WorkCellMDP(base, CalibratedBackend(base), seed=4)
    mdp.reset(1)
    plain.reset(1)
    rng = np.random.default_rng(0)
    shaped, raw, done = 0.0, 0.0, False
    while not done:
        a = int(rng.integers(3))
        _, r, done = mdp.step(a)
        _, q, _ = plain.step(a)
        shaped, raw = shaped + r, raw + q
    assert shaped == pytest.approx(raw - _score(base, "feedback-tuned", 4, 1), rel=1e-9, abs=1e-6)


def test_doing_what_the_reference_does_earns_nothing_at_every_step() -> None:
    cfg = load_config(PAPER_CONFIG, {"line": {"shift_hours": 1.0}, "rl": {"reward_reference": "static"}})
    mdp = WorkCellMDP(cfg, CalibratedBackend(cfg), seed=0)
    mdp.reset(0)
    done = False
    while not done:
        _, r, done = mdp.step(1)  # hold SF 1.0: the static controller's run, draw for draw
        assert r == pytest.approx(0.0, abs=1e-9)


def test_a_bad_reference_is_one_line() -> None:
    cfg = load_config(PAPER_CONFIG, {"rl": {"reward_reference": "no-such-controller"}})
    mdp = WorkCellMDP(cfg, CalibratedBackend(cfg), seed=0)
    with pytest.raises(TwinError, match="no-such-controller"):
        mdp.reset(0)


def test_a_reference_that_names_no_controller_is_refused_before_the_run_folder_is_made(tmp_path):
    from helpers import one_line_error, run_twin

    config = tmp_path / "c.toml"
    config.write_text('[rl]\nreward_reference = "bogus"\n')
    out = tmp_path / "run"
    one_line_error(run_twin("train", "--config", config, "--episodes", "1", "--out", out), "rl.reward_reference: policy 'bogus'")
    assert not out.exists()
