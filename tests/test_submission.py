"""`twin leaderboard --policy SPEC`: a submission (an SB3 zip with its wrapper, a policy folder,
module:Class) evaluated on the held-out stream and written as a row with its digest, the config's
digest and the twin's version, and flagged as a shipped row is."""

import shutil
from pathlib import Path

import numpy as np
import pytest

from helpers import REPO, one_line_error, run_twin


def _constant_dqn_zip(path: Path, env_id: str, action: int, algo: str = "DQN") -> Path:
    """An SB3 DQN (or QR-DQN) on ``env_id`` whose network picks ``action`` for every observation:
    its last layer's weights zero, its bias one-hot."""
    import gymnasium
    import torch

    import twin.env  # noqa: F401
    from twin.env.wrappers import ScaledObservation

    env = ScaledObservation(gymnasium.make(env_id))
    if algo == "DQN":
        from stable_baselines3 import DQN

        model = DQN("MlpPolicy", env, seed=0, device="cpu", learning_starts=10, buffer_size=100)
        last = model.policy.q_net.q_net[-1]
        bias = torch.zeros(env.action_space.n)
    else:
        from sb3_contrib import QRDQN

        model = QRDQN("MlpPolicy", env, seed=0, device="cpu", learning_starts=10, buffer_size=100)
        last = model.policy.quantile_net.quantile_net[-1]
        bias = torch.zeros(last.out_features).view(model.policy.quantile_net.n_quantiles, -1)  # (quantiles, actions)
    with torch.no_grad():
        last.weight.zero_()
        bias[..., action] = 1.0
        last.bias.copy_(bias.reshape(-1))
    model.save(path)
    env.close()
    return path


@pytest.mark.slow
def test_the_zip_learners_are_told_apart_and_a_bad_zip_is_one_line(tmp_path) -> None:
    import gymnasium
    from stable_baselines3 import A2C, PPO

    from twin.errors import TwinError
    from twin.experiments.submission import SB3Policy, sb3_algo

    env = gymnasium.make("CartPole-v1")
    PPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu").save(tmp_path / "ppo.zip")
    A2C("MlpPolicy", env, device="cpu").save(tmp_path / "a2c.zip")
    assert sb3_algo(tmp_path / "ppo.zip") == "PPO" and sb3_algo(tmp_path / "a2c.zip") == "A2C"
    assert sb3_algo(_constant_dqn_zip(tmp_path / "dqn.zip", "twin/Paper-v0", 1)) == "DQN"
    assert sb3_algo(_constant_dqn_zip(tmp_path / "qr.zip", "twin/Paper-v0", 2, "QRDQN")) == "QRDQN"
    assert SB3Policy(tmp_path / "qr.zip")(np.zeros(10, np.float32)) == 2  # the quantiles' mean picks action 2
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    with pytest.raises(TwinError, match="not a Stable-Baselines3 zip"):
        sb3_algo(tmp_path / "bad.zip")


def test_a_digest_is_of_the_policy_files_and_none_for_a_built_in(tmp_path) -> None:
    from twin.experiments.submission import spec_digest

    assert spec_digest("static") == spec_digest("feedback") == "-"
    folder = tmp_path / "p"
    shutil.copytree(REPO / "policies" / "feedback-tuned", folder)
    before = spec_digest(str(folder))
    (folder / "tuning.csv").write_text("changed\n")  # not a file that decides
    assert spec_digest(str(folder)) == before and len(before) == 12
    (folder / "controller.toml").write_text((folder / "controller.toml").read_text() + "\n")
    assert spec_digest(str(folder)) != before
    (tmp_path / "m.zip").write_bytes(b"abc")
    import hashlib
    assert spec_digest(str(tmp_path / "m.zip")) == hashlib.sha256(b"abc").hexdigest()[:12]


def test_a_held_out_play_is_twin_evaluates_run_to_the_bit() -> None:
    # the paper's id, action 1 (hold) at every decision from SF 1: the static controller, cycle for cycle
    from twin.config import CONFIGS, config_to_dict, load_config
    from twin.env.heldout import evaluate_policy
    from twin.experiments.evaluate import seed_job
    from twin.experiments.submission import play_heldout

    runs = play_heldout("twin/Paper-v0", lambda obs: 1, seeds=2, weeks=1, wrapper="raw")
    cfg = load_config(CONFIGS / "paper.toml")
    days = len(cfg.line.working_days)
    for k, run in enumerate(runs):
        ref = seed_job((config_to_dict(cfg), "calibrated", "static", k, days, ()))
        assert run["decisions"]["sf_digest"] == ref["decisions"]["sf_digest"]
        assert run["cost_per_good_product"] == ref["cost_per_good_product"]
        assert run["good_products"] == ref["good_products"]
        assert run["decisions"]["actions"][1] == sum(run["decisions"]["actions"]) > 0
    other = evaluate_policy("twin/Paper-v0", lambda obs: 1, seeds=2, weeks=1)
    assert other["metrics"]["cost_per_good_product"]["values"] == [r["cost_per_good_product"] for r in runs]


@pytest.mark.slow
def test_a_zip_submission_is_a_row_flagged_as_a_shipped_row_is(tmp_path) -> None:
    from twin.experiments.leaderboard import config_digest, leaderboard, markdown
    from twin.experiments.submission import spec_digest

    zipped = str(_constant_dqn_zip(tmp_path / "hold.zip", "twin/Paper-v0", 1))
    board = leaderboard("paper", seeds=2, weeks=1, progress=False, policies=(zipped,), entries="baselines",
                        serial=True)
    mine = board["rows"][-1]
    assert mine["submitted"] and mine["label"] == "hold.zip (submitted)" and mine["sha256"] == spec_digest(zipped)
    assert mine["decisions"]["flag"] == "identical to static; constant action 1 (hold)"
    static = next(r for r in board["rows"] if r["spec"] == "static")
    assert mine["metrics"]["cost_per_good_product"]["values"] == static["metrics"]["cost_per_good_product"]["values"]
    assert mine["score"]["values"] == [0.0, 0.0]
    from twin.config import CONFIGS, load_config
    import twin
    assert board["config_sha256"] == config_digest(load_config(CONFIGS / "paper.toml"))
    text = markdown(board, "2026-12-25", "twin leaderboard")
    assert f"config sha256 {board['config_sha256']}, twin {twin.__version__}" in text
    assert "| hold.zip (submitted) | 0.0 ± 0.0 |" in text and "**identical to static; constant action 1" in text


def test_bad_submissions_are_one_line(tmp_path) -> None:
    (tmp_path / "x.zip").write_bytes(b"junk")
    one_line_error(run_twin("leaderboard", "--scenario", "paper", "--policy", tmp_path / "x.zip", "--seeds", "1",
                            "--weeks", "1"), "not a Stable-Baselines3 zip")
    one_line_error(run_twin("leaderboard", "--scenario", "paper", "--policy", "nosuch:Thing", "--seeds", "1"),
                   "no module named 'nosuch'")
    one_line_error(run_twin("leaderboard", "--scenario", "paper", "--scores-csv", tmp_path / "s.csv"),
                   "--scores-csv writes the per-run scores of --replicate rows")
    one_line_error(run_twin("leaderboard", "--scenario", "paper", "--replicate", tmp_path, "--seeds", "1"),
                   "no seed_<n>/ folder with a policy")
    bad = run_twin("leaderboard", "--scenario", "paper", "--wrapper", "odd")
    assert bad.returncode == 2 and "invalid choice: 'odd'" in bad.stderr


@pytest.mark.slow
def test_action_1_of_the_targets_id_is_the_shipped_rival_cycle_for_cycle() -> None:
    # twin/RealisticTargets-v2's action 1 is buffer target 5 with the learner config's gain 1.0 and
    # filter 0.5: policies/feedback-tuned's keys, so the two paths give one SF digest
    from twin.config import CONFIGS, config_to_dict, load_config
    from twin.experiments.evaluate import seed_job
    from twin.experiments.submission import play_heldout

    (run,) = play_heldout("twin/RealisticTargets-v2", lambda obs: 1, seeds=1, weeks=1)
    cfg = load_config(CONFIGS / "realistic_learner.toml")
    ref = seed_job((config_to_dict(cfg), "calibrated", str(REPO / "policies" / "feedback-tuned"), 0,
                    len(cfg.line.working_days), ()))
    assert run["decisions"]["sf_digest"] == ref["decisions"]["sf_digest"]
    assert (run["good_products"], run["cost_per_good_product"]) == (ref["good_products"], ref["cost_per_good_product"])
