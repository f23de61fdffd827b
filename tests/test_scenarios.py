"""One Gymnasium id per shipped scenario, and its dm_env twin: Gymnasium's env checker and
dm_env's conformance tests on every id, the step's outcome in ``info``, the episode lengths,
the seeding, the actions named in the error, and frames of the cell."""

import dm_env
import gymnasium
import numpy as np
import pytest
from dm_env import test_utils
from gymnasium.utils.env_checker import check_env

import twin.env
from twin.config import CONFIGS, load_config
from twin.env.envs import DmWorkCell, GymWorkCell
from twin.env.mdp import INFO_KEYS
from twin.env.registration import DEPRECATED, SCENARIOS, make_dm, scenario_config
from twin.errors import TwinError

IDS = tuple(SCENARIOS)


def test_every_shipped_scenario_has_an_id() -> None:
    shipped = {p.name for p in CONFIGS.glob("*.toml")}
    assert set(SCENARIOS.values()) == shipped
    for env_id in IDS:
        assert env_id in gymnasium.registry
        assert scenario_config(env_id).is_file()
    with pytest.raises(TwinError, match="unknown environment id"):
        make_dm("twin/Nowhere-v0")


@pytest.mark.filterwarnings("ignore:twin/WorkCell-v0 is deprecated")
@pytest.mark.parametrize("env_id", (*IDS, *DEPRECATED))
def test_every_id_passes_gymnasiums_env_checker(env_id) -> None:
    env = gymnasium.make(env_id, episode="shift")
    check_env(env.unwrapped)  # with the spec: also the rgb_array frames of a fresh env
    assert env.unwrapped.mdp.cfg == load_config(scenario_config(env_id))  # the scenario's own config, not the defaults
    held = gymnasium.make(env_id, stream="heldout", weeks=1)
    check_env(held.unwrapped, skip_render_check=True)  # the held-out stream is an environment too


def _conformance(env_id: str) -> type:
    class Conformance(test_utils.EnvironmentTestMixin):
        def make_object_under_test(self):
            return make_dm(env_id, episode="shift", seed=3)

    import unittest

    return type(f"TestDm_{env_id.split('/')[1].replace('-', '_')}", (Conformance, unittest.TestCase), {})


for _env_id in IDS:
    _cls = _conformance(_env_id)
    globals()[_cls.__name__] = _cls  # dm_env's own conformance tests, one class per id
del _cls, _env_id


@pytest.mark.parametrize("env_id", IDS)
def test_info_is_the_steps_outcome_and_adds_up_to_the_lines_totals(env_id) -> None:
    env = gymnasium.make(env_id, episode="shift")
    obs, info = env.reset(seed=4)
    assert set(INFO_KEYS) <= set(info) and info["episode_index"] == 0 and "episode" not in info
    totals = dict.fromkeys(INFO_KEYS, 0.0)
    done, steps, cost = False, 0, 0.0
    rng = np.random.default_rng(0)
    while not done:
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(env.action_space.n)))
        assert set(INFO_KEYS) <= set(info) and not terminated
        for k in INFO_KEYS:
            assert np.isfinite(info[k]) and (info[k] >= 0 or k == "speed_factor"), k
            totals[k] += info[k]
        assert info["cost"] >= 0 and (truncated or not any(k.startswith("kpi_") for k in info))
        cost += info["cost"]
        done, steps = truncated, steps + 1
    assert info["kpi_good_products"] == totals["good_products"] and info["kpi_defects"] == totals["defects"]
    assert cost == pytest.approx(totals["protective_stops"] + totals["safety_slowdown_s"] / 50.0)
    line = env.unwrapped.mdp.line
    shifts = list(line.shifts.values())
    assert totals["good_products"] == line.counters.delivered
    assert totals["defects"] == line.counters.scrapped
    assert totals["energy_j"] == pytest.approx(sum(s.energy_j for s in shifts))
    assert totals["robot_idle_s"] == pytest.approx(sum(s.robot_idle_s for s in shifts))
    assert totals["safety_slowdown_s"] == pytest.approx(sum(s.safety_slowdown_s for s in shifts))
    assert totals["products"] == line.counters.finished
    assert line.t_robot == pytest.approx(load_config(scenario_config(env_id)).line.shift_hours * 3600.0)
    with pytest.raises(twin.env.mdp.EpisodeOver):
        env.unwrapped.step(0)


def test_episode_lengths_and_seeding() -> None:
    cfg = load_config(scenario_config("twin/Paper-v0"))
    day_s = 3 * cfg.line.shift_hours * 3600.0
    week = GymWorkCell(cfg, episode="week")
    week.reset(seed=0)
    assert week.mdp.line.horizon == pytest.approx(5 * day_s)
    assert GymWorkCell(cfg, episode="day").mdp.cfg.rl.episode_days == 1
    with pytest.raises(TwinError, match="episode must be one of shift, day, week"):
        GymWorkCell(cfg, episode="month")

    def play(env, seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        for a in [0, 2, 2, 1, 0, 2] * 10:
            out.append(env.step(a)[0])
        return np.array(out)

    a = GymWorkCell(scenario_config("twin/Realistic-v1"), episode="shift")
    b = GymWorkCell(scenario_config("twin/Realistic-v1"), episode="shift")
    assert np.array_equal(play(a, 9), play(b, 9))  # same seed, same episode
    assert not np.array_equal(play(a, 9), play(a, 10))
    dm = make_dm("twin/Realistic-v1", episode="shift", seed=9)
    ts = dm.reset()
    assert np.allclose(ts.observation, play(a, 9)[0], rtol=1e-6)  # float64 there, float32 here
    assert isinstance(dm, DmWorkCell) and dm.step(0).step_type == dm_env.StepType.MID and set(INFO_KEYS) <= set(dm.info)


def test_the_action_error_names_the_configs_own_actions() -> None:
    env = gymnasium.make("twin/RealisticTargets-v2", episode="shift").unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"0 \(buffer target 2\), 1 \(buffer target 5\) or 2 \(buffer target 9\)"):
        env.step(5)
    paper = gymnasium.make("twin/Paper-v0", episode="shift").unwrapped
    paper.reset(seed=0)
    with pytest.raises(ValueError, match=r"0 \(slower\), 1 \(hold\) or 2 \(faster\)"):
        paper.step(-1)
    dm = make_dm("twin/RealisticTargets-v2", episode="shift")
    dm.reset()
    with pytest.raises(ValueError, match="buffer target 9"):
        dm.step(3)


def test_frames_show_the_buffers_fill_on_the_calibrated_backend() -> None:
    env = gymnasium.make("twin/Paper-v0", episode="shift", render_mode="rgb_array")
    env.reset(seed=0)
    empty = env.render()
    assert empty.shape == (360, 480, 3) and empty.dtype == np.uint8
    while env.unwrapped.mdp.line.buffer_count < 8:  # the fastest speed fills the buffer
        env.step(2)
    full = env.render()
    assert np.abs(full.astype(int) - empty.astype(int)).sum(axis=2).astype(bool).mean() > 0.002
    assert GymWorkCell().render() is None
    with pytest.raises(TwinError, match="render_mode"):
        GymWorkCell(render_mode="human")


@pytest.mark.slow
def test_the_physics_backend_renders_its_own_cell() -> None:
    env = gymnasium.make("twin/Default-v1", backend="physics", episode="shift", render_mode="rgb_array")
    env.reset(seed=0)
    first = env.render()
    env.step(1)
    assert not np.array_equal(first, env.render())
