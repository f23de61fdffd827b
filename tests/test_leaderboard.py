"""`twin leaderboard`: every controller and learner on one scenario, paired with feedback-tuned,
on Ray; it writes nothing but the --out file it is given."""

import os
from pathlib import Path

import pytest

from twin.experiments.leaderboard import ENTRIES, SCENARIOS, leaderboard, markdown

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
    assert len(table) == 1 + len(shipped)  # the header and one row per entry
    rival = next(line for line in table if line.startswith("| feedback-tuned"))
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
    assert proc.stdout == f"wrote {out} (2 rows)\n"  # the table goes to --out only (printed without it)
    _check_board(out.read_text(), few)
    assert out.read_text().splitlines()[0] == "## paper (`twin/configs/paper.toml`)"


@pytest.mark.slow
@pytest.mark.ray
def test_the_leaderboard_ranks_every_shipped_entry() -> None:
    proc = run_twin("leaderboard", "--scenario", "paper", "--seeds", "2", "--weeks", "1", check=True)
    _check_board(proc.stdout, ENTRIES)


def test_bad_leaderboard_calls_are_one_line(tmp_path) -> None:
    assert set(SCENARIOS) == {"paper", "default", "realistic"}
    bad = run_twin("leaderboard", "--scenario", "moon")
    assert bad.returncode == 2 and "invalid choice: 'moon'" in bad.stderr
    one_line_error(run_twin("leaderboard", "--scenario", "paper", "--out", tmp_path / "x.txt"), "must end in .md")
    one_line_error(run_twin("leaderboard", "--scenario", "paper", "--out", tmp_path), "is an existing folder")
    board = {"scenario": "paper", "config": "twin/configs/paper.toml", "seeds": [0], "weeks": 1, "rows": [],
             "missing": ["x"]}
    assert "Not in this checkout's policies/: x." in markdown(board, "2026-12-17", "twin leaderboard")
    with pytest.raises(Exception, match="--scenario must be one of"):
        leaderboard("moon")
