"""A policy carries the config it was trained under (issue 34, part 7): the embedded config is
parsed and checked on load (a bad one is one line, exit 2, naming the file), and a run under
another cell or process window gets one warning line naming the difference."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from helpers import REPO, one_line_error, resave_policy, run_twin

PAPER = REPO / "twin/configs/paper.toml"
REALISTIC = REPO / "twin/configs/realistic.toml"
MACHINE_TENDING = REPO / "twin/configs/machine_tending.toml"

SHIPPED = [("policies/dqn", PAPER), ("policies/target-dqn", REALISTIC), ("policies/observer-dqn", REALISTIC),
           ("policies/reference-dqn", REALISTIC), ("policies/sb3-ppo", REALISTIC), ("policies/sb3-qrdqn", REALISTIC)]
SHIPPED += [(str(p.parent.relative_to(REPO)), PAPER)
            for p in sorted((REPO / "policies/studies").rglob("policy.json"))]
"""Every shipped policy with the config its docs name: docs/learning.md and the leaderboard's
commands for the learners; the paper's study policies were trained with policies/dqn under the
twin before the process window and the safety function, i.e. paper.toml's process today."""


def _warnings(stderr: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith("twin: warning:")]


def _copy(src: str, tmp_path: Path) -> Path:
    dst = tmp_path / Path(src).name
    shutil.copytree(REPO / src, dst)
    return dst


def _as_if_trained_beside_todays_ssm(src: str, tmp_path: Path, manifest: dict | None = None) -> Path:
    """A copy of the shipped policy ``src`` whose embedded config has today's [safety] (the
    shipped SSM policies were trained before its cited parameters: tests of other keys would
    see those too), sealed anew, with other ``manifest`` fields replaced."""
    import tomllib

    import tomli_w

    from twin.dqn.checkpoint import load_policy_files

    old = load_policy_files(REPO / src)[0]
    data = tomllib.loads(old["config_toml"])
    data["safety"] = {"mode": data.get("safety", {}).get("mode", "ssm")}
    return resave_policy(REPO / src, tmp_path / Path(src).name, {"config_toml": tomli_w.dumps(data), **(manifest or {})})


@pytest.mark.parametrize("policy, config", SHIPPED, ids=[p for p, _ in SHIPPED])
def test_every_shipped_policy_loads_without_a_warning_under_the_config_it_ships_for(policy, config, capsys,
                                                                                    monkeypatch):
    from twin.config import load_config
    from twin.control.registry import make_controller
    from twin.dqn import trained_config
    from twin.robot.backends import cycle_table

    monkeypatch.setattr(trained_config, "_WARNED", set())  # warned once per process: as if this were the first load

    cfg = load_config(config)
    make_controller(str(REPO / policy), cfg, cycle_table(cfg))
    err = capsys.readouterr().err
    if cfg.safety.mode == "off":
        assert _warnings(err) == [], err
        return
    # Trained beside the SSM before its parameters were cited (2026-12-25: ISO 13855's K, UR's
    # stopping tables, the sensor's T_r, C = 128 mm): one line naming those keys, and nothing else.
    (line,) = _warnings(err)
    named = line.split(" (", 1)[1].split(")", 1)[0]
    keys = [part.split(" ")[0] for part in named.split(", ") if not part.startswith("and ")]
    assert keys and all(k.startswith("safety.") for k in keys), line


def test_the_papers_policy_under_its_config_runs_silent_and_under_the_realistic_window_says_so_once(tmp_path):
    """The issue's case: the paper's DQN (trained when no speed made a defect, the robot alone)
    under realistic.toml scraps nearly everything (0.2% first-pass yield); it now says why."""
    policy = _copy("policies/dqn", tmp_path)
    ok = run_twin("simulate", "--config", PAPER, "--policy", policy, "--days", "1", check=True)
    assert ok.stderr == ""
    proc = run_twin("simulate", "--config", REALISTIC, "--policy", policy, "--days", "1", check=True)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"twin: warning: {policy} was trained on cell glue-join (safety.mode off, "
                               "process.dispenser_max_flow_mm3_s 100000"), lines[0]
    assert "but runs on glue-join (safety.mode ssm, process.dispenser_max_flow_mm3_s 125" in lines[0]
    assert lines[0].endswith("; its decisions may not transfer")


def test_another_cell_is_one_warning_line_naming_both_cells(tmp_path):
    policy = _as_if_trained_beside_todays_ssm("policies/target-dqn", tmp_path)
    proc = run_twin("simulate", "--config", MACHINE_TENDING, "--policy", policy, "--days", "1", check=True)
    assert proc.stderr.strip().splitlines() == [
        f"twin: warning: {policy} was trained on cell glue-join but runs on machine-tending; its decisions may "
        "not transfer"], proc.stderr


@pytest.mark.parametrize("overlay, args, named", [
    ("[line]\nbuffer_capacity = 6\n", (), ("line.buffer_capacity 10", "line.buffer_capacity 6")),
    ("[robot]\nspeed_max = 1.2\n", (), ("robot.speed_max 1.5", "robot.speed_max 1.2")),
    ("", ("--target-per-hour", "80"), ("line.target_per_hour 72", "line.target_per_hour 80")),
    ("[safety]\nreaction_time_s = 0.2\n", (), ("safety.reaction_time_s none", "safety.reaction_time_s 0.2")),
], ids=["buffer", "speed-range", "target-rate", "safety"])
def test_another_process_window_is_one_warning_line_naming_the_key(tmp_path, overlay, args, named):
    """Only the key (and its two values) that differs; the cell is the same."""
    policy = _as_if_trained_beside_todays_ssm("policies/target-dqn", tmp_path)
    config = tmp_path / "run.toml"
    config.write_text(f'extends = "{REALISTIC}"\n{overlay}', encoding="utf-8")
    from twin.control.registry import make_controller
    from twin.config import load_config
    from twin.robot.backends import cycle_table
    import contextlib
    import io

    cfg = load_config(config, {"line": {"target_per_hour": float(args[1])}} if args else None)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        make_controller(str(policy), cfg, cycle_table(cfg))
        make_controller(str(policy), cfg, cycle_table(cfg))  # built again (evaluate does): still one line
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"twin: warning: {policy} was trained on cell glue-join ("), lines
    trained, run = lines[0].split(" but runs on ")
    assert named[0] in trained and named[1] in run, lines[0]
    assert trained.endswith(f"{named[0]})") and run.startswith(f"glue-join ({named[1]}); "), lines[0]


def test_another_process_window_is_named_by_its_key_for_a_speed_step_policy(tmp_path, capsys):
    """The paper's DQN under paper.toml with a wider bead: a key that would need a table sweep to
    run, but loading the policy (a speed_step one needs no cycle table) already says it."""
    from twin.config import load_config
    from twin.control.registry import make_controller

    policy = _copy("policies/dqn", tmp_path)
    config = tmp_path / "run.toml"
    config.write_text(f'extends = "{PAPER}"\n[process]\nbead_width_mm = 2.5\n', encoding="utf-8")
    make_controller(str(policy), load_config(config), None)
    assert capsys.readouterr().err.splitlines() == [
        f"twin: warning: {policy} was trained on cell glue-join (process.bead_width_mm 2) but runs on glue-join "
        "(process.bead_width_mm 2.5); its decisions may not transfer"]


def test_an_edited_cell_file_is_another_cell(tmp_path):
    """A policy records its cell file's digest; the same name with another digest is named so."""
    policy = _as_if_trained_beside_todays_ssm("policies/target-dqn", tmp_path, {"cell_digest": "0123456789abcdef"})
    proc = run_twin("simulate", "--config", REALISTIC, "--policy", policy, "--days", "1", check=True)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "trained on cell glue-join (cell digest 0123456789abcdef) but runs on glue-join (cell " \
        "digest " in lines[0], proc.stderr


def test_a_policy_trained_here_records_its_cell_and_runs_silent_under_its_own_config(tmp_path):
    from twin.cell.spec import load_cell
    from twin.dqn.checkpoint import load_policy_files

    config = tmp_path / "short.toml"
    config.write_text(f'extends = "{PAPER}"\n[dqn]\nepisodes = 1\nreplay_size = 64\n', encoding="utf-8")
    run_twin("--quiet", "train", "--config", config, "--out", tmp_path / "run", "--episodes", "1", check=True)
    manifest = load_policy_files(tmp_path / "run")[0]
    assert manifest["cell_digest"] == load_cell("glue-join").digest()
    proc = run_twin("simulate", "--config", config, "--policy", tmp_path / "run", "--days", "1", check=True)
    assert _warnings(proc.stderr) == [], proc.stderr
    proc = run_twin("simulate", "--config", REALISTIC, "--policy", tmp_path / "run", "--days", "1", check=True)
    assert len(_warnings(proc.stderr)) == 1 and "safety.mode off" in proc.stderr, proc.stderr


@pytest.mark.parametrize("config_toml, fragments", [
    ("[robot\nspeed_max = 1.5\n", ("config_toml", "is not valid TOML")),
    ("[robot]\nspeed_max = -1.0\n", ("robot.speed_max",)),
    ("[robot]\nspeed_max = \"fast\"\n", ("robot.speed_max",)),
    ("[robot]\nwarp = 9\n", ("robot.warp is not a known key",)),
    ("[robot]\nspeed_min = 1.4\nspeed_max = 0.9\n", ("robot.speed_min (1.4) is above robot.speed_max (0.9)",)),
    ("a = " + "[" * 5000 + "]" * 5000 + "\n", ("config_toml",)),
    (5, ("config_toml must be a string",)),
], ids=["not-toml", "out-of-range", "wrong-type", "unknown-key", "inverted-range", "deep", "not-a-string"])
def test_a_corrupt_embedded_config_is_one_line_exit_2_naming_the_file(tmp_path, config_toml, fragments):
    """The manifest is sealed anew (anyone can recompute its SHA-256), so the config itself is checked."""
    policy = resave_policy(REPO / "policies/target-dqn", tmp_path / "p", {"config_toml": config_toml})
    proc = run_twin("simulate", "--config", REALISTIC, "--policy", policy, "--days", "1")
    one_line_error(proc, str(policy / "policy.json"), *fragments)


def test_a_corrupt_embedded_config_of_a_library_learner_is_refused_too(tmp_path):
    policy = resave_policy(REPO / "policies/sb3-ppo", tmp_path / "p", {"config_toml": "[line]\nbuffer_capacity = 0\n"})
    one_line_error(run_twin("simulate", "--config", REALISTIC, "--policy", policy, "--days", "1"),
                   str(policy / "policy.json"), "line.buffer_capacity")


@pytest.mark.slow
@pytest.mark.ray
def test_held_out_seeds_on_ray_warn_once_not_per_seed_or_worker(tmp_path):
    """Each Ray worker loads the policy again; only the driver says it (measured 78 s here)."""
    policy = _copy("policies/dqn", tmp_path)
    proc = run_twin("evaluate", "--config", REALISTIC, "--policy", policy, "--seeds", "2", "--weeks", "1",
                    "--reference", "static", check=True)
    assert len(_warnings(proc.stderr)) == 1, proc.stderr
