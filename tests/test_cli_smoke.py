"""One end-to-end run of each remaining CLI command with tiny budgets."""

import csv

import pytest

from helpers import run_twin


def _twin(*argv, check=True):
    proc = run_twin(*argv)
    if check:
        assert proc.returncode == 0, (proc.stdout, proc.stderr)
    return proc


@pytest.fixture
def short_config(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text("[line]\nshift_hours = 0.2\n[dqn]\ncheckpoint_every = 1\nbatch_size = 8\n")
    return path


def test_train_then_resume_refusal_and_evaluate(tmp_path, short_config):
    out = tmp_path / "run"
    proc = _twin("train", "--config", short_config, "--episodes", "2", "--out", out)
    assert "trained 2 episodes" in proc.stdout
    rows = list(csv.DictReader(open(out / "metrics.csv")))
    assert [r["episode"] for r in rows] == ["0", "1"]
    again = _twin("train", "--config", short_config, "--episodes", "2", "--out", out, check=False)
    assert again.returncode == 2 and "--resume" in again.stderr
    proc = _twin("evaluate", "--policy", out, "--weeks", "1", "--config", short_config, "--plots", tmp_path / "p")
    assert "static" in proc.stdout and (tmp_path / "p" / "fig7_idle_products.png").is_file()


@pytest.mark.ray
def test_the_grid_study_writes_its_csv_and_figure(tmp_path, monkeypatch):
    from twin.experiments import studies

    # Two of the grid's 18 networks: the command end to end (the whole grid: test_rl_hardening's).
    monkeypatch.setattr(studies, "GRID_NODES", studies.GRID_NODES[:1])
    monkeypatch.setattr(studies, "GRID_LRS", studies.GRID_LRS[:1])
    _twin("study", "grid", "--sizes", "200", "--steps", "10", "--out", tmp_path / "grid")
    assert (tmp_path / "grid" / "grid.csv").is_file() and (tmp_path / "grid" / "fig5_grid.png").is_file()
    rows = list(csv.DictReader(open(tmp_path / "grid" / "grid.csv")))
    assert len(rows) == 2 * 1 * 1 and all(float(r["test_rmse"]) > 0 for r in rows)


@pytest.mark.slow
def test_the_gamma_reward_study_writes_its_csv_and_figure(tmp_path, short_config):
    """Six short trainings (the fast suite trains in test_train_then_resume_refusal_and_evaluate)."""
    _twin("study", "gamma-reward", "--config", short_config, "--episodes", "1", "--out", tmp_path / "gr")
    rows = list(csv.DictReader(open(tmp_path / "gr" / "gamma_reward.csv")))
    assert {(r["reward"], r["gamma"]) for r in rows} == {(w, g) for w in ("penalty", "scaled")
                                                         for g in ("0.1", "0.7", "0.9")}
    assert (tmp_path / "gr" / "fig8_gamma_reward.png").is_file()


def test_render_still_and_compare_clip(tmp_path):
    _twin("render", "--still", "--camera", "closeup", "--size", "320x240", "--out", tmp_path / "c.png")
    assert (tmp_path / "c.png").stat().st_size > 1000
    proc = _twin("render", "--compare", "static,feedback", "--seconds", "1", "--fps", "10", "--speedup", "5",
                 "--size", "160x120", "--out", tmp_path / "cmp.mp4")
    assert "10 frames" in proc.stdout and (tmp_path / "cmp.mp4").is_file()
    bad = _twin("render", "--size", "640x", "--out", tmp_path / "x.mp4", check=False)
    assert bad.returncode == 2 and "--size must look like 640x480" in bad.stderr


def test_benchmarks_run_and_print_their_figures():
    proc = _twin("bench", "--line", "--days", "2")
    assert "ms wall per simulated day" in proc.stdout
