"""Optional observations, each off by default: the operator's phase and the time left in it,
the upstream state; the layout a policy records and loads back."""

import numpy as np
import pytest

from twin.config import PAPER_CONFIG, REALISTIC_CONFIG, load_config
from twin.env.envs import GymWorkCell
from twin.env.mdp import LAYOUTS, OBS_NAMES, obs_names

ALL = {"rl": {"observe_next_break": True, "observe_operator_phase": True, "observe_upstream": True}}


def test_the_papers_layout_stays_the_default_and_the_options_append_in_order() -> None:
    assert obs_names(load_config(PAPER_CONFIG)) == OBS_NAMES
    assert obs_names(load_config(REALISTIC_CONFIG)) == OBS_NAMES
    names = obs_names(load_config(REALISTIC_CONFIG, ALL))
    assert names == OBS_NAMES + ("next_break_s", "operator_phase", "operator_phase_left_s", "upstream_stopped",
                                 "upstream_state_s")
    assert names in LAYOUTS and obs_names(load_config(REALISTIC_CONFIG, {"rl": {"observe_upstream": True}})) in LAYOUTS


def test_the_operator_phase_and_the_upstream_state_are_what_the_line_does() -> None:
    cfg = load_config(REALISTIC_CONFIG, ALL)
    env = GymWorkCell(cfg, episode="shift")
    obs, _ = env.reset(seed=3)
    line = env.mdp.line
    ends = np.array(cfg.human.motion.phase_ends)
    phases, stopped_seen = set(), 0
    done = False
    while not done:
        seen = line.observe()
        phase, left = seen.operator_phase, seen.operator_phase_left_s
        phases.add(phase)
        if line._h_busy:
            _, t_take, _, _, ct, _, _ = line._h_job
            x = (seen.t - t_take) / ct
            assert phase == min(int(np.searchsorted(ends, x, side="right")), 4)
            assert left == pytest.approx(max(ends[phase] - x, 0.0) * ct, abs=1e-9) and left <= ct
        else:
            assert phase == 5 and left == 0.0
        inside = [s for s in line._stoppages if s[0] <= seen.t < s[1]]
        assert seen.upstream_stopped == int(bool(inside))
        if inside:
            stopped_seen += 1
            assert seen.upstream_state_s == pytest.approx(seen.t - inside[0][0])
        else:
            before = [s for s in line._stoppages if s[1] <= seen.t]
            assert seen.upstream_state_s == pytest.approx(seen.t - (before[-1][1] if before else 0.0))
        assert env.observation_space.contains(obs)
        obs, _, _, done, _ = env.step(int(env.np_random.integers(3)))
    assert {2, 5} <= phases and len(phases) >= 3  # mostly work, sometimes starved, at times reach or return
    assert stopped_seen >= 1


def test_a_policy_records_its_layout_and_acts_on_it(tmp_path) -> None:
    from twin.dqn.policy import load_policy_controller
    from twin.experiments.train import train

    cfg = load_config(REALISTIC_CONFIG, {**ALL, "line": {"shift_hours": 1.0, "break_starts_h": [0.5],
                                                          "break_minutes": [10.0]},
                                         "dqn": {"episodes": 2, "batch_size": 8}})
    train(cfg, tmp_path / "run", progress=False)
    policy = load_policy_controller(tmp_path / "run", cfg)
    assert policy.names == obs_names(cfg) and len(policy.names) == 15
