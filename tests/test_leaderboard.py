"""`twin leaderboard`: every controller and learner on one scenario, paired with that scenario's
tuned rival, on Ray; it writes nothing but the --out file it is given. Every Gymnasium id has a
board and a rival tuned on its own config; replicated rows report rliable's statistics across
training runs."""

import os
import shutil
from pathlib import Path

import pytest

from twin.experiments.leaderboard import ENTRIES, RIVALS, SCENARIOS, leaderboard, markdown

from helpers import REPO, one_line_error, run_twin


def _tree() -> dict:
    skip = {".git", ".venv", "__pycache__", ".pytest_cache", "site", ".gl"}
    out = {}
    for root, dirs, files in os.walk(REPO):
        dirs[:] = [d for d in dirs if d not in skip and not d.endswith(".egg-info")]
        for f in files:
            path = Path(root) / f
            out[str(path)] = path.stat().st_mtime_ns
    return out


def _check_board(text: str, entries) -> None:
    table = [line for line in text.splitlines() if line.startswith("| ")]
    shipped = [e for e in entries if not e.spec.startswith("policies/") or (REPO / e.spec).is_dir()]
    assert len(table) == 2 + len(shipped)  # the header, the rival and one row per entry
    rival = next(line for line in table if line.startswith("| feedback tuned on paper (the rival)"))
    assert "+0.0000 ± 0.0000" in rival and "+0 ± 0" in rival  # paired with itself
    assert "twin leaderboard --scenario paper --seeds 2 --weeks 1" in text


@pytest.mark.ray
def test_the_leaderboard_pairs_its_rows_with_the_rival_and_writes_only_its_out_file(tmp_path, monkeypatch) -> None:
    from twin.experiments import leaderboard as board

    few = tuple(e for e in ENTRIES if e.spec in ("static", "feedback-tuned"))
    assert len(few) == 2
    monkeypatch.setattr(board, "ENTRIES", few)
    before = _tree()
    out = tmp_path / "board.md"
    proc = run_twin("leaderboard", "--scenario", "paper", "--seeds", "2", "--weeks", "1", "--out", out, check=True)
    assert _tree() == before  # nothing written into the source tree
    assert proc.stdout == f"wrote {out} (3 rows)\n"  # the table goes to --out only (printed without it)
    _check_board(out.read_text(), few)
    assert out.read_text().splitlines()[0] == "## paper (`twin/configs/paper.toml`)"


@pytest.mark.slow
@pytest.mark.ray
def test_the_leaderboard_ranks_every_shipped_entry() -> None:
    proc = run_twin("leaderboard", "--scenario", "paper", "--seeds", "2", "--weeks", "1", check=True)
    _check_board(proc.stdout, ENTRIES)


def test_bad_leaderboard_calls_are_one_line(tmp_path) -> None:
    bad = run_twin("leaderboard", "--scenario", "moon")
    assert bad.returncode == 2 and "invalid choice: 'moon'" in bad.stderr
    one_line_error(run_twin("leaderboard", "--scenario", "paper", "--out", tmp_path / "x.txt"), "must end in .md")
    one_line_error(run_twin("leaderboard", "--scenario", "paper", "--out", tmp_path), "is an existing folder")
    board = {"scenario": "paper", "config": "twin/configs/paper.toml", "seeds": [0], "weeks": 1, "rows": [],
             "missing": ["x"]}
    assert "Not in this checkout's policies/: x." in markdown(board, "2026-12-17", "twin leaderboard")
    with pytest.raises(Exception, match="--scenario must be one of"):
        leaderboard("moon")


# -- issue 35, parts 1 and 6: honest rows and a normalised score ------------------------------
def test_a_learned_policy_that_is_the_rival_is_flagged_with_its_histogram_and_every_row_is_scored() -> None:
    from twin.config import CONFIGS, load_config
    from twin.experiments.evaluate import PLANNER, evaluate_seeds

    cfg = load_config(CONFIGS / "realistic.toml", {"line": {"working_days": ["mon"]}})  # a week of one day
    ppo, dqn = str(REPO / "policies" / "sb3-ppo"), str(REPO / "policies" / "target-dqn")
    result = evaluate_seeds(cfg, "calibrated", ["static", str(PLANNER), ppo, dqn], seeds=2, weeks=1,
                            progress=False, serial=True)
    flags = result["decisions"]
    # the shipped PPO picks buffer target 5 at every decision: with gain 1.0 and filter 0.5 that is
    # feedback-tuned, cycle for cycle, on every seed
    assert flags[ppo]["flag"] == "identical to feedback-tuned; constant action 1 (buffer target 5)"
    hist = flags[ppo]["actions"]
    assert hist["buffer target 2"] == hist["buffer target 9"] == 0 and hist["buffer target 5"] > 250
    assert result["paired"][ppo]["cost_per_good_product"]["values"] == [0.0, 0.0]  # what the flag says
    assert flags[dqn]["flag"] is None and sum(v > 0 for v in flags[dqn]["actions"].values()) >= 2
    assert flags["static"]["actions"] is None and flags["static"]["flag"] is None
    assert flags[str(PLANNER)]["flag"] is None
    # the score: 0 for static, 100 for the planner, the rest by hand from the per-seed costs
    score = result["normalised_score"]
    assert score["static"]["values"] == [0.0, 0.0] and score[str(PLANNER)]["values"] == [100.0, 100.0]
    cost = {n: p["cost_per_good_product"]["values"] for n, p in result["policies"].items()}
    for k in range(2):
        s0, s100 = cost["static"][k], cost[str(PLANNER)][k]
        assert score[dqn]["values"][k] == pytest.approx(100 * (s0 - cost[dqn][k]) / (s0 - s100))
    assert result["anchors"] == {"static": "static", "planner": str(PLANNER)}


def test_decisions_flag_identical_runs_and_one_action_and_nothing_else() -> None:
    from twin.experiments.evaluate import decisions_of, normalised_score

    run = lambda digest, actions=None: {"sf_digest": digest, "actions": actions,  # noqa: E731
                                        "action_names": None if actions is None else ["slower", "hold", "faster"]}
    made = {"static": [run("a"), run("b")], "learned": [run("a", [0, 9, 0]), run("b", [0, 4, 0])],
            "half": [run("a", [1, 1, 0]), run("c", [2, 0, 0])], "feedback": [run("x"), run("y")],
            "mine:Copy": [run("x"), run("y")]}
    out = decisions_of(made)
    assert out["learned"]["flag"] == "identical to static; constant action 1 (hold)"
    assert out["learned"]["actions"] == {"slower": 0, "hold": 13, "faster": 0}
    assert out["static"]["identical_to"] == ["learned"] and out["static"]["actions"] is None
    assert out["static"]["flag"] is None  # a baseline is not flagged for the learner that collapsed onto it
    assert out["half"]["flag"] is None  # the same on one seed only; two actions
    assert out["feedback"]["flag"] == "identical to mine:Copy"  # two controllers, one set of decisions
    assert out["mine:Copy"]["flag"] == "identical to feedback"
    assert normalised_score(0.05, 0.07, 0.04) == pytest.approx(100 * 0.02 / 0.03)
    assert normalised_score(0.08, 0.07, 0.04) < 0 and normalised_score(0.03, 0.07, 0.04) > 100
    assert normalised_score(None, 0.07, 0.04) is None and normalised_score(0.05, 0.04, 0.04) is None


def test_the_markdown_table_shows_the_score_and_the_flag() -> None:
    cell = {"mean": 0.04, "ci95": 0.001, "values": [0.04]}
    metrics = {m: cell for m in ("cost_per_good_product", "good_products", "idle_s", "energy_per_good_product_wh",
                                 "oee")}
    row = {"label": "SB3 PPO", "spec": "policies/sb3-ppo", "made_by": "twin train", "training": "1 s",
           "metrics": metrics, "paired": metrics, "score": {"mean": 86.2, "ci95": 5.7, "values": [86.2]},
           "decisions": {"flag": "identical to feedback-tuned; constant action 1 (buffer target 5)",
                         "actions": {"buffer target 2": 0, "buffer target 5": 466, "buffer target 9": 0}}}
    board = {"scenario": "realistic", "config": "twin/configs/realistic.toml", "seeds": [0], "weeks": 1,
             "rows": [row], "missing": []}
    text = markdown(board, "2026-12-25", "twin leaderboard")
    header, line = [t for t in text.splitlines() if t.startswith("| ")][0], text.splitlines()[-1]
    assert header.startswith("| policy | score | EUR per good product |") and "| decisions |" in header
    assert line.startswith("| SB3 PPO | 86.2 ± 5.7 |")
    assert ("**identical to feedback-tuned; constant action 1 (buffer target 5)**; buffer target 2 0%, "
            "buffer target 5 100%, buffer target 9 0%") in line


# -- issue 35, part 4: an open leaderboard over every id, each with its own rival ---------------
def test_every_gymnasium_id_has_a_board_and_a_rival_tuned_on_its_own_config() -> None:
    import tomllib

    from twin.env.registration import SCENARIOS as IDS

    assert sorted(SCENARIOS.values()) == sorted(IDS)  # one board per id, none left out
    seen = set()
    for key, env_id in SCENARIOS.items():
        rival = RIVALS[key]
        folder = REPO / rival.spec
        doc = tomllib.loads((folder / "controller.toml").read_text())
        assert doc["kind"] == "feedback"
        assert doc["tuned_on"]["config"] == f"twin/configs/{IDS[env_id]}"  # tuned here, not borrowed
        assert doc["tuned_on"]["seeds"] == [1000, 1001, 1002] and doc["tuned_on"]["weeks"] == 1
        assert f"--config twin/configs/{IDS[env_id]} " in rival.made_by and rival.made_by.endswith(rival.spec)
        assert rival.spec == f"policies/rivals/{key}"
        assert len((folder / "tuning.csv").read_text().splitlines()) == 1 + 84  # every grid point
        seen.add(str(folder))
    assert len(seen) == len(SCENARIOS)


def test_a_scenario_is_named_by_its_key_or_its_id_or_all() -> None:
    from twin.experiments.leaderboard import scenario_keys

    assert scenario_keys("twin/TwoShift-v1") == ["two-shift"] and scenario_keys("paper") == ["paper"]
    assert scenario_keys("all") == list(SCENARIOS)
    with pytest.raises(Exception, match="--scenario must be one of"):
        scenario_keys("moon")


@pytest.mark.slow
def test_a_replicated_row_reports_iqm_and_probability_of_improvement_from_its_runs(tmp_path) -> None:
    import csv

    import numpy as np
    from scipy import stats

    from twin.experiments.replication import scores_csv

    runs = tmp_path / "runs"
    studies = sorted((REPO / "policies" / "studies" / "gamma_reward").glob("*/policy.json"))[:2]
    for seed, src in zip((3, 7, 11), [REPO / "policies" / "dqn", *[p.parent for p in studies]]):
        shutil.copytree(src, runs / f"seed_{seed}")
    (runs / "seed_12").mkdir()  # not finished: no policy.json, not a run
    board = leaderboard("paper", seeds=2, weeks=1, progress=False, entries="baselines", replicate=(str(runs),),
                        serial=True, reps=2000)
    (rep,) = board["replicated"]
    assert rep["seeds"] == [3, 7, 11] and rep["summary"]["runs"] == 3 and rep["summary"]["tasks"] == 2
    lines = list(csv.DictReader(scores_csv(board["scores"]).splitlines()))
    assert len(lines) == 3 * 2 and {r["training_seed"] for r in lines} == {"3", "7", "11"}
    score = np.array([float(r["score"]) for r in lines]).reshape(3, 2)  # runs x held-out seeds
    assert rep["summary"]["iqm"]["estimate"] == pytest.approx(stats.trim_mean(score.ravel(), 0.25))
    rival = next(r for r in board["rows"] if r["spec"].endswith("rivals/paper"))["score"]["values"]
    by_hand = np.mean([(s > rival[k]) + 0.5 * (s == rival[k]) for row in score for k, s in enumerate(row)])
    assert rep["summary"]["poi"]["estimate"] == pytest.approx(by_hand)
    for r in lines:  # the paired difference is the run's less the rival's, on the same seed
        assert float(r["paired_cost"]) == pytest.approx(float(r["cost_per_good_product"])
                                                        - float(r["rival_cost_per_good_product"]))
    s = rep["summary"]
    assert s["iqm"]["low"] <= s["iqm"]["estimate"] <= s["iqm"]["high"]
    text = markdown(board, "2026-12-25", "twin leaderboard")
    assert "| runs (seeds 3, 7, 11) | 3 |" in text
