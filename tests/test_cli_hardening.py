"""The CLI as an adversary tries it: every bad number, path and backend is one line, exit 2, nothing left behind."""

import os
import subprocess
import sys

import pytest

from twin.config import load_config
from twin.errors import TwinError

from helpers import REPO, one_line_error, run_twin, spawn_twin


_twin = run_twin
_one_line_error = one_line_error


@pytest.mark.parametrize("argv, flag", [
    (("cycle", "--seed", "-1"), "--seed"),
    (("cycle", "--seed", str(2**32)), "--seed"),
    (("simulate", "--seed", "99999999999999999999"), "--seed"),
    (("evaluate", "--policy", "static", "--seed", "-1"), "--seed"),
    (("train", "--seed", "-1", "--out", "{tmp}/run"), "--seed"),
    (("cycle", "--cycles", "0"), "--cycles"),
    (("simulate", "--days", "0"), "--days"),
    (("simulate", "--target-per-hour", "nan"), "--target-per-hour"),
    (("simulate", "--target-per-hour", "inf"), "--target-per-hour"),
    (("simulate", "--target-per-hour", "1e300"), "--target-per-hour"),
    (("simulate", "--shift-order", "1\u0661" + "3"), "--shift-order"),
    (("simulate", "--start-weekday", "sun"), "--start-weekday"),
    (("evaluate", "--policy", "static", "--target-per-hour", "0"), "--target-per-hour"),
    (("evaluate", "--policy", "static", "--weeks", "0"), "--weeks"),
    (("study", "gamma-reward", "--episodes", "0", "--out", "{tmp}/s"), "--episodes"),
    (("study", "gamma-reward", "--episodes", "-2", "--out", "{tmp}/s"), "--episodes"),
    (("study", "grid", "--sizes", "0", "--out", "{tmp}/s"), "--sizes"),
    (("study", "grid", "--steps", "0", "--out", "{tmp}/s"), "--steps"),
    (("bench", "--cycles", "0"), "--cycles"),
    (("bench", "--repeats", "0"), "--repeats"),
    (("render", "--fps", "100000", "--out", "{tmp}/v.mp4"), "--fps"),
    (("validate", "--log", "x.csv", "--tolerance", "nan"), "--tolerance"),
    (("validate", "--log", "x.csv", "--break-threshold", "-5"), "--break-threshold"),
    (("train", "--episodes", "0", "--out", "{tmp}/run"), "--episodes"),
    (("simulate", "--backend", "warp"), "--backend"),
])
def test_every_numeric_flag_is_checked_where_it_enters(tmp_path, argv, flag):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    proc = _twin(*argv)
    _one_line_error(proc, flag)
    assert list(tmp_path.iterdir()) == []  # nothing created, not even an empty --out


def test_usage_errors_are_one_line_in_the_twins_form():
    _one_line_error(_twin("simulate", "--bogus"), "unrecognized arguments: --bogus")
    _one_line_error(_twin(), "required")
    _one_line_error(_twin("evaluate"), "--policy")


def test_version_and_python_dash_m():
    proc = spawn_twin("--version")
    assert proc.returncode == 0 and proc.stdout.strip().startswith("twin ")


@pytest.mark.parametrize("argv, message", [
    (("simulate", "--trace", "{tmp}/missing/t.csv"), "folder {tmp}/missing does not exist"),
    (("simulate", "--trace", "{tmp}"), "is an existing folder"),
    (("simulate", "--trace", "{tmp}/t.txt"), "must end in .csv"),
    (("calibrate", "--log", "x.csv", "--out", "{tmp}"), "is an existing folder"),
    (("render", "--still", "--out", "{tmp}/nope/s.png"), "does not exist"),
    (("render", "--out", "{tmp}"), "is an existing folder"),
    (("evaluate", "--policy", "static", "--plots", "{tmp}/f.png"), "is an existing file"),
])
def test_output_paths_are_checked_before_any_work(tmp_path, argv, message):
    (tmp_path / "f.png").write_bytes(b"x")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    proc = _twin(*argv)
    _one_line_error(proc, message.replace("{tmp}", str(tmp_path)))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir(mode=0o555)
    _one_line_error(_twin("simulate", "--trace", ro / "t.csv"), "not writable")


def test_flag_values_are_named_as_flags_not_as_the_default_config():
    with pytest.raises(TwinError) as err:
        load_config(overrides={"line": {"target_per_hour": -1.0}}, flags={"line.target_per_hour": "--target-per-hour"})
    assert str(err.value).startswith("--target-per-hour must be greater than 0")
    assert "default.toml" not in str(err.value)


@pytest.mark.parametrize("text, message", [
    ("[line]\nshift_hours = 25\n", "line.shift_hours must be at most 8"),
    ("[line]\nbuffer_capacity = 11\n", "line.buffer_capacity (11) is more than the cell's 10 buffer slots"),
    ("[dqn]\nbatch_size = 64\nreplay_size = 32\n", "dqn.batch_size (64) is larger than dqn.replay_size (32)"),
    ("[line]\ntarget_per_hour = 1e300\n", "line.target_per_hour must be at most 3600"),
    ("[line]\ntarget_per_hour = nan\n", "must be finite"),
    ("[line]\nshift_order = \"1\u0661" + "3\"\n", "line.shift_order must be operator digits, one per shift of the day"),
    ("[robot]\nspeed_max = 3.5\n", "within the cell glue-join's physical range 0.5 .. 3"),
    ("[line]\nday_start_hour = 24.0\n", "line.day_start_hour must be less than 24"),
])
def test_config_numbers_and_invariants_against_the_cell(tmp_path, text, message):
    path = tmp_path / "c.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(TwinError) as err:
        load_config(path)
    assert message in str(err.value) and str(path) in str(err.value)


def test_a_config_with_a_utf8_bom_loads(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf[line]\ntarget_per_hour = 80.0\n")
    assert load_config(path).line.target_per_hour == 80.0


def test_a_buffer_larger_than_the_mjcf_fails_at_load_on_both_backends(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[line]\nbuffer_capacity = 12\n")
    for backend in ("calibrated", "physics"):
        _one_line_error(_twin("simulate", "--backend", backend, "--config", path), "buffer_capacity (12)")


@pytest.mark.parametrize("argv", [("simulate", "--days", "1"), ("cycle", "--cycles", "1")])
def test_only_rendering_needs_gl(argv):
    proc = spawn_twin(*argv, env={"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"})
    assert proc.returncode == 0, proc.stderr


def test_rendering_without_its_gl_backend_is_one_line(tmp_path):
    proc = spawn_twin("render", "--still", "--out", tmp_path / "s.png", env={"MUJOCO_GL": "osmesa"})
    _one_line_error(proc, "MUJOCO_GL='osmesa'", "apt-get install")


def test_a_new_table_goes_to_the_cache_never_the_source_tree(tmp_path, monkeypatch):
    from twin.robot.table import TABLE_DIR, CycleTable

    monkeypatch.setenv("TWIN_CACHE_DIR", str(tmp_path / "cache"))
    path = CycleTable.path_for("0123456789abcdef")
    assert path.parent == tmp_path / "cache" / "calibration"
    assert REPO not in path.parents
    # The committed default table is still found where it is shipped.
    from twin.cell.spec import load_cell
    from twin.motion.params import MotionParams

    assert CycleTable.path_for(CycleTable.key_for(load_cell(), MotionParams())).parent == TABLE_DIR


def test_commands_write_nothing_into_the_source_tree(tmp_path):
    before = subprocess.run(["git", "status", "--porcelain", "--ignored", "--untracked-files=all"], cwd=REPO,
                            capture_output=True, text=True).stdout
    assert _twin("simulate", "--days", "1", "--trace", tmp_path / "t.csv", cwd=tmp_path).returncode == 0
    assert _twin("cycle", cwd=tmp_path).returncode == 0
    after = subprocess.run(["git", "status", "--porcelain", "--ignored", "--untracked-files=all"], cwd=REPO,
                           capture_output=True, text=True).stdout
    changed = {line for line in after.splitlines() if "__pycache__" not in line and ".pytest_cache" not in line} - \
              {line for line in before.splitlines()}
    assert not changed, changed


@pytest.mark.parametrize("argv, flag", [
    (("cycle", "--mjcf", ""), "--mjcf"),
    (("build-cell", "--out", ""), "--out"),
    (("render", "--size", "", "--out", "{tmp}/v.mp4"), "--size"),
    (("validate", "--log", ""), "--log"),
    (("simulate", "--config", ""), "--config"),
])
def test_an_empty_value_is_refused_never_taken_as_the_default(tmp_path, argv, flag):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    _one_line_error(_twin(*argv), f"{flag} is empty")


@pytest.mark.parametrize("argv, flag", [
    (("cycle", "--speed", "0_1"), "--speed"),
    (("cycle", "--speed", "\uff11"), "--speed"),  # a full-width digit
    (("cycle", "--speed", "0x1"), "--speed"),
    (("cycle", "--speed", "1e309"), "--speed"),
    (("cycle", "--cycles", "+-1"), "--cycles"),
    (("cycle", "--cycles", "1_0"), "--cycles"),
    (("simulate", "--target-per-hour", "1_000"), "--target-per-hour"),
    (("render", "--seconds", "1_0", "--out", "{tmp}/v.mp4"), "--seconds"),
    (("render", "--start", "-100", "--out", "{tmp}/v.mp4"), "--start"),
])
def test_numbers_on_the_command_line_are_plain_ascii_decimals(tmp_path, argv, flag):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    _one_line_error(_twin(*argv), f"argument {flag}: ")


def test_a_config_files_mistake_is_named_in_the_file_not_as_a_flag(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[line]\nshift_order = 123\n")
    _one_line_error(_twin("simulate", "--config", path), f"config {path}: line.shift_order must be a string")
    # a flag given on the command line overrides the file, and its own mistakes name the flag
    assert _twin("simulate", "--config", path, "--shift-order", "213").returncode == 0


def test_a_deeply_nested_config_is_one_line(tmp_path):
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 20000 + "]" * 20000 + "\n")
    _one_line_error(_twin("simulate", "--config", path), "nested too deeply")


def test_a_write_that_fails_after_the_checks_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    # The checks refuse /proc before the run; with them passed, the write itself fails there.
    _one_line_error(_twin("simulate", "--trace", "/proc/t.csv"), "--trace /proc/t.csv: no file can be written")
    import twin.io

    monkeypatch.setattr(twin.io, "_file_can_be_made", lambda folder, flag, target: None)
    _one_line_error(_twin("simulate", "--trace", "/proc/t.csv"), "cannot write /proc/t.csv")


def test_plots_folders_are_not_created_when_the_run_fails(tmp_path):
    _one_line_error(_twin("evaluate", "--policy", "nonexistent", "--plots", tmp_path / "p" / "q"), "nonexistent")
    assert not (tmp_path / "p").exists()


@pytest.mark.parametrize("delay_s", [0.3, 0.8, 1.5])
def test_sigterm_at_any_moment_of_start_up_is_clean(tmp_path, delay_s):
    import signal
    import time

    proc = subprocess.Popen([sys.executable, "-m", "twin", "--quiet", "simulate", "--days", "60", "--trace",
                             str(tmp_path / "t.csv")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    # Killed before Python set up the handler (no output), or the twin's own exit.
    assert proc.returncode in (-signal.SIGTERM, 143), (proc.returncode, err)
    assert "Traceback" not in err and err.strip() in ("", "twin: terminated")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_sigterm_during_a_ray_sweep_stops_it_at_once_and_leaves_no_table(tmp_path):
    """A config with a new slowdown key sweeps for an hour in Ray jobs of minutes each; a
    SIGTERM while the driver waits on them ends the run within seconds (the driver waits in
    short slices), the workers' jobs cancelled and no table written."""
    import signal
    import time

    config = tmp_path / "c.toml"
    config.write_text("[human.motion]\nreach_share = 0.1\ntake_share = 0.06\n")
    cache = tmp_path / "cache"
    proc = subprocess.Popen([sys.executable, "-m", "twin", "simulate", "--days", "1", "--config", str(config)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, TWIN_CACHE_DIR=str(cache)))
    try:
        first = proc.stderr.readline()
        assert "sweeping the cell glue-join's safety slowdown" in first, first
        time.sleep(15.0)  # Ray up, the first jobs running
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:  # a failed check must not leave an hour's sweep running
            proc.terminate()
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    assert time.monotonic() - sent < 20.0
    assert proc.returncode == 143, (proc.returncode, err)
    assert "Traceback" not in err and err.strip().splitlines()[-1] == "twin: terminated", err
    assert [p for p in cache.rglob("*") if p.is_file()] == []


def test_a_reader_that_goes_away_ends_the_command_quietly():
    """`twin simulate | head -1`, the reader gone before the output: no BrokenPipeError
    traceback, the exit status of a command ended by SIGPIPE (141)."""
    read_end, write_end = os.pipe()
    os.close(read_end)  # every write to stdout now fails with EPIPE
    try:
        proc = subprocess.run([sys.executable, "-m", "twin", "--quiet", "simulate", "--days", "1"],
                              stdout=write_end, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write_end)
    assert proc.returncode == 141 and proc.stderr == "", proc.stderr
