"""Physics-backed environments in parallel: twin/Default-v1 with the physics backend under
Gymnasium's AsyncVectorEnv (and SB3's SubprocVecEnv where SB3 is installed), and `twin train
--envs N`, N environment copies on Ray actors feeding one learner, resuming exactly."""

import gymnasium
import numpy as np
import pytest
import torch

import twin.env  # noqa: F401  (registers twin/Default-v1)
from twin.config import load_config
from twin.errors import TwinError
from twin.experiments.train import METRICS_HEADER, train

from helpers import policy_weights

SHORT = {"line": {"shift_hours": 0.25}, "dqn": {"episodes": 4, "checkpoint_every": 2, "batch_size": 8,
                                                "target_sync": 20}}


def _physics_env(seed: int):
    # "twin.env:" makes gymnasium import twin.env (which registers the id) in a fresh worker process
    return lambda: gymnasium.make("twin.env:twin/Default-v1", backend="physics", seed=seed)


def _one_env_trace(seed: int, actions: list[int]) -> list[np.ndarray]:
    env = gymnasium.make("twin/Default-v1", backend="physics", seed=seed)
    obs = [env.reset(options={"episode": 0})[0]]
    for a in actions:
        obs.append(env.step(a)[0])
    env.close()
    return obs


@pytest.mark.slow
def test_the_physics_env_runs_under_async_vector_env_with_the_numbers_of_single_envs() -> None:
    actions = [2, 2, 0]
    envs = gymnasium.vector.AsyncVectorEnv([_physics_env(0), _physics_env(1)], context="spawn")
    try:
        obs, _ = envs.reset(options={"episode": 0})
        got = [obs]
        for a in actions:
            obs, reward, terminated, truncated, info = envs.step(np.array([a, a]))
            assert np.isfinite(reward).all() and not terminated.any()
            got.append(obs)
    finally:
        envs.close()
    for k in (0, 1):
        want = _one_env_trace(k, actions)
        np.testing.assert_array_equal(np.array([o[k] for o in got]), np.array(want))
    assert not np.array_equal(got[-1][0], got[-1][1])  # two seeds, two operators' days


@pytest.mark.slow
def test_the_physics_env_runs_under_sb3_subproc_vec_env() -> None:
    vec_env = pytest.importorskip("stable_baselines3.common.vec_env")
    envs = vec_env.SubprocVecEnv([_physics_env(0), _physics_env(1)], start_method="spawn")
    try:
        obs = envs.reset()
        assert obs.shape == (2, envs.observation_space.shape[0])
        obs, reward, done, info = envs.step(np.array([1, 2]))
        assert np.isfinite(reward).all() and not done.any()
    finally:
        envs.close()


def _metrics(path) -> list[str]:
    lines = path.read_text().splitlines()
    assert lines[0].split(",") == list(METRICS_HEADER)
    return [line.rsplit(",", 1)[0] for line in lines[1:]]  # wall_s is wall-clock time


@pytest.mark.ray
@pytest.mark.slow
def test_two_env_copies_on_ray_train_one_learner_and_resume_exactly(tmp_path) -> None:
    cfg = load_config(overrides=SHORT)
    whole = tmp_path / "whole"
    train(cfg, whole, seed=2, progress=False, envs=2)
    rows = _metrics(whole / "metrics.csv")
    assert [int(r.split(",")[0]) for r in rows] == [0, 1, 2, 3]
    broken = tmp_path / "broken"
    train(cfg, broken, seed=2, progress=False, envs=2, stop_after=2)
    assert len(_metrics(broken / "metrics.csv")) == 2 and not (broken / "policy.json").exists()
    with pytest.raises(TwinError, match="trained with --envs 2"):
        train(cfg, broken, seed=2, progress=False, resume=True)
    train(cfg, broken, seed=2, progress=False, resume=True, envs=2)
    assert _metrics(broken / "metrics.csv") == rows
    a, b = policy_weights(whole), policy_weights(broken)
    assert set(a) == set(b) and all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.ray
@pytest.mark.slow
def test_an_episode_is_the_same_on_a_ray_copy_as_in_this_process() -> None:
    from twin.env.workers import LocalEnvs, RayEnvs

    cfg = load_config(overrides=SHORT)
    local, remote = LocalEnvs(cfg, "calibrated", 9), RayEnvs(cfg, "calibrated", 9, 2)
    try:
        assert np.array_equal(local.reset(0, 3), remote.reset(1, 3))
        remote.reset(0, 0)  # the other copy plays another episode meanwhile
        for a in [2, 2, 1, 0, 2, 1, 1]:
            (o1, r1, d1), = local.step({0: a}).values()
            stepped = remote.step({0: 1, 1: a})
            o2, r2, d2 = stepped[1]
            assert np.array_equal(o1, o2) and r1 == r2 and d1 == d2
    finally:
        remote.close()


@pytest.mark.ray
@pytest.mark.slow
def test_more_copies_than_cpus_are_all_placed() -> None:
    import os

    from twin.env.workers import RayEnvs

    n = (os.cpu_count() or 1) + 1
    envs = RayEnvs(load_config(overrides=SHORT), "calibrated", 0, n)
    try:
        for k in range(n):
            envs.reset(k, k)
        stepped = envs.step({k: 1 for k in range(n)})
        assert sorted(stepped) == list(range(n))
    finally:
        envs.close()


def test_bad_env_counts_are_refused(tmp_path) -> None:
    cfg = load_config(overrides=SHORT)
    for bad in (0, 65, 1.5, True):
        with pytest.raises(TwinError, match="--envs must be a whole number from 1 to 64"):
            train(cfg, tmp_path / "x", progress=False, envs=bad)
    assert not (tmp_path / "x").exists()
