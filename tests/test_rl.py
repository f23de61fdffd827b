"""The MDP, its environments, the DQN learner, checkpoints and policies."""

import json
import pickle

import dm_env
import gymnasium
import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import check_env

import twin.env  # noqa: F401  (registers twin/Default-v1)
from twin.config import load_config
from twin.errors import TwinError
from twin.dqn.agent import DQNAgent
from twin.env.envs import DmWorkCell, GymWorkCell
from twin.env.mdp import OBS_NAMES, WorkCellMDP, reward_range
from twin.dqn.normalize import MinMaxNormalizer
from twin.dqn.policy import load_policy_controller
from twin.experiments.train import METRICS_HEADER, train

from helpers import policy_weights, resave_policy, run_twin

SHORT = {"line": {"shift_hours": 0.25}, "dqn": {"episodes": 4, "checkpoint_every": 1, "batch_size": 8,
                                                "target_sync": 20}}


@pytest.mark.parametrize("reward", ["penalty", "weighted", "scaled"])
def test_environments_follow_their_specs_for_random_episodes(reward):
    cfg = load_config(overrides={"line": {"shift_hours": 0.5}, "rl": {"reward": reward}})
    lo, hi = reward_range(cfg)
    rng = np.random.default_rng(0)
    env = DmWorkCell(cfg, seed=1)
    spec = env.observation_spec()
    for _ in range(3):
        ts = env.reset()
        assert ts.first()
        steps = 0
        while not ts.last():
            spec.validate(ts.observation)
            assert ts.observation.shape == (len(OBS_NAMES),) and np.all(np.isfinite(ts.observation))
            ts = env.step(int(rng.integers(3)))
            assert np.isfinite(ts.reward) and lo <= ts.reward <= hi
            steps += 1
        assert ts.step_type == dm_env.StepType.LAST and steps > 50
    genv = gymnasium.make("twin/Default-v1", config=cfg)
    obs, _ = genv.reset(seed=3)
    for _ in range(100):
        assert genv.observation_space.contains(obs)
        obs, r, terminated, truncated, info = genv.step(genv.action_space.sample())
        assert np.isfinite(r) and lo <= r <= hi
        if terminated or truncated:  # a day ends in a truncation (a time limit)
            obs, _ = genv.reset()


def test_gymnasium_env_checker_and_pickling():
    env = GymWorkCell(load_config(overrides={"line": {"shift_hours": 0.25}}))
    check_env(env)
    clone = pickle.loads(pickle.dumps(env))
    a, _ = env.reset(seed=5)
    b, _ = clone.reset(seed=5)
    assert np.array_equal(a, b)
    for action in [0, 2, 2, 1, 0]:
        assert np.array_equal(env.step(action)[0], clone.step(action)[0])


def test_actions_move_the_speed_factor_within_bounds(calibrated):
    cfg = load_config(overrides={"line": {"shift_hours": 0.25}})
    mdp = WorkCellMDP(cfg, calibrated, seed=0)
    mdp.reset(0)
    speeds = []
    for action in [2] * 15 + [0] * 30:
        mdp.step(action)
        speeds.append(mdp.speed)
    assert speeds[0] == pytest.approx(1.05) and max(speeds) == pytest.approx(1.5)
    assert min(speeds) == pytest.approx(0.5)


def test_normalizer_rescales_stored_raw_observations():
    norm = MinMaxNormalizer(2)
    norm.update([0.0, 5.0])
    norm.update([10.0, 5.0])
    assert np.allclose(norm(np.array([5.0, 5.0])), [0.5, 0.0])
    norm.update([20.0, 7.0])
    assert np.allclose(norm(np.array([5.0, 6.0])), [0.25, 0.5])


@pytest.mark.parametrize("options", [{}, {"huber": True}, {"double_dqn": True}, {"grad_clip": 0.5},
                                     {"hidden": [10, 10]}])
def test_fast_gradient_step_equals_autograd_with_adam(options):
    cfg = load_config(overrides={"dqn": {**options, "target_sync": 3}}).dqn
    torch.manual_seed(0)
    fast = DQNAgent(cfg, 10, 3)
    ref = DQNAgent(cfg, 10, 3)
    ref.online.load_state_dict(fast.online.state_dict())
    ref.target.load_state_dict(fast.target.state_dict())
    optimizer = torch.optim.Adam(ref.params, lr=cfg.lr)
    rng = np.random.default_rng(0)
    for _ in range(7):
        o, n = rng.random((32, 10)), rng.random((32, 10))
        a, r = rng.integers(0, 3, 32), rng.normal(0, 3, 32)
        assert fast.train_step(o, a, r, n) == pytest.approx(ref.train_step_autograd(o, a, r, n, optimizer), rel=1e-10)
    for p, q in zip(fast.params, ref.params):
        assert torch.allclose(p, q, atol=1e-12)
    for p, q in zip(fast.target.parameters(), ref.target.parameters()):
        assert torch.allclose(p, q, atol=1e-12)


def _metrics(path):
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == list(METRICS_HEADER)
    return [line.rsplit(",", 1)[0] for line in lines[1:]]  # wall_s is wall-clock time


def test_resumed_training_equals_an_uninterrupted_run(tmp_path):
    cfg = load_config(overrides=SHORT)
    whole = tmp_path / "whole"
    train(cfg, whole, seed=3, progress=False)
    broken = tmp_path / "broken"
    train(cfg, broken, seed=3, progress=False, stop_after=2)
    assert len(_metrics(broken / "metrics.csv")) == 2 and not (broken / "policy.json").exists()
    train(cfg, broken, seed=3, progress=False, resume=True)
    assert _metrics(broken / "metrics.csv") == _metrics(whole / "metrics.csv")
    a, b = policy_weights(whole), policy_weights(broken)
    assert set(a) == set(b) and all(torch.equal(a[k], b[k]) for k in a)
    for name in ("config.toml", "run.json", "checkpoint.safetensors", "training.png", "model.safetensors"):
        assert (whole / name).is_file()


def test_bad_checkpoints_and_policies_give_clear_errors(tmp_path):
    cfg = load_config(overrides=SHORT)
    run = tmp_path / "run"
    train(cfg, run, seed=0, progress=False, episodes=1)
    manifest = (run / "policy.json").read_bytes()
    weights = (run / "model.safetensors").read_bytes()
    cases = {
        "truncated": (manifest[: len(manifest) // 2], weights, "not JSON"),
        "garbage": (b"not a policy at all", weights, "not JSON"),
        "short weights": (manifest, weights[: len(weights) // 2], "do not match the SHA-256"),
    }
    for label, (text, data, message) in cases.items():
        bad = tmp_path / label
        bad.mkdir()
        (bad / "policy.json").write_bytes(text)
        (bad / "model.safetensors").write_bytes(data)
        with pytest.raises(TwinError, match=message):
            load_policy_controller(bad, cfg)
    other = tmp_path / "other"
    other.mkdir()
    (other / "policy.json").write_text('{"format": "something-else"}\n')
    with pytest.raises(TwinError, match="is not a twin-policy/2 manifest"):
        load_policy_controller(other, cfg)
    # sealed anew, so that the shape check is reached
    resave_policy(run, tmp_path / "mismatch", manifest={"hidden": [7]})
    with pytest.raises(TwinError, match="does not match its declared network"):
        load_policy_controller(tmp_path / "mismatch", cfg)
    (tmp_path / "empty").mkdir()
    with pytest.raises(TwinError, match="has no policy.json"):
        load_policy_controller(tmp_path / "empty", cfg)
    (run / "checkpoint.safetensors").write_bytes(b"\x00" * 10)
    with pytest.raises(TwinError, match="is damaged or not a twin checkpoint"):
        train(cfg, run, seed=0, progress=False, resume=True)


def test_a_policy_folder_never_unpickles(tmp_path):
    """A pickle of the earlier torch format is never loaded, whatever it holds: the folder is
    refused with the conversion command, and a pickle named as the manifest is not JSON."""
    import pickle

    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    (tmp_path / "evil").mkdir()
    (tmp_path / "evil" / "policy.pt").write_bytes(pickle.dumps({"kind": "twin-dqn-policy/1", "payload": Evil()}))
    with pytest.raises(TwinError, match="earlier torch format .*twin convert"):
        load_policy_controller(tmp_path / "evil", load_config())
    (tmp_path / "evil" / "policy.json").write_bytes(pickle.dumps(Evil()))
    with pytest.raises(TwinError, match="not JSON"):
        load_policy_controller(tmp_path / "evil", load_config())


def test_the_shipped_policy_simulates_and_evaluates_from_a_fresh_checkout():
    # Under the config it was trained for: the paper's line, robot alone (the default config's SSM
    # nudges its cycle times, and this DQN, trained without a process window, then speeds up past it).
    proc = run_twin("simulate", "--config", "twin/configs/paper.toml", "--policy", "policies/dqn", "--json", check=True)
    sim = json.loads(proc.stdout)
    assert sim["totals"]["products"] > 1500
    proc = run_twin("evaluate", "--config", "twin/configs/paper.toml", "--policy", "policies/dqn", "--weeks", "1", "--json", check=True)
    out = json.loads(proc.stdout)
    assert set(out["policies"]) == {"policies/dqn", "static", "feedback"}
    for result in out["policies"].values():
        assert set(result["totals"]) >= {"products", "scrapped", "robot_idle_s", "human_idle_s", "idle_s",
                                            "good_products", "energy_per_good_product_wh", "defects"}
        assert set(result["by_weekday"]) == {"mon", "tue", "wed", "thu", "fri"}
        assert "demand_80" in result and "score" in result
    dqn, static = out["policies"]["policies/dqn"]["totals"], out["policies"]["static"]["totals"]
    assert dqn["idle_s"] < static["idle_s"] and dqn["products"] >= static["products"]
