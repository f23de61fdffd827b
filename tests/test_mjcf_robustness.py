"""A cell MJCF that compiles but is physically unusable, or a simulation that
blows up, ends in one line ``twin: error: ...`` (exit 2): no traceback, no
flood of MuJoCo warnings on stderr, no MUJOCO_LOG.TXT in the working directory,
no huge allocation. Also the render pre-roll bound (one working day).

The bad MJCFs are edited copies of assets/mjcf/cell.xml's text written to
tmp_path (the file is self-contained: no mesh or texture files)."""

import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin import cli
from twin.cell.compose import CELL_XML
from twin.cell.load import MAX_TIMESTEP_S, load_cell_model
from twin.errors import TwinError
from twin.motion.profile import MAX_MOVE_S, JointPath, duration, sample
from twin.render.record import PREROLL_RATE, _preroll_notice, check_clip

ROOT = Path(__file__).resolve().parents[1]
OPTION = '<option timestep="0.0025" integrator="implicitfast">'
SERVO = '<general forcerange="-150 150" gainprm="2000" biasprm="0 -2000"/>'
BASE_MASS = 'mass="4" diaginertia'


def _variant(tmp_path: Path, old: str, new: str, name: str = "bad.xml") -> Path:
    text = Path(CELL_XML).read_text()
    assert text.count(old) >= 1, f"{old!r} is no longer in cell.xml; update this test"
    path = tmp_path / name
    path.write_text(text.replace(old, new))
    return path


def _run_cli(tmp_path: Path, mjcf: Path) -> subprocess.CompletedProcess:
    """``twin cycle --mjcf`` in a subprocess with tmp_path as the working directory,
    so MuJoCo's C-level output (printf, MUJOCO_LOG.TXT) would be seen."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "twin", "cycle", "--mjcf", str(mjcf)], cwd=tmp_path,
                          capture_output=True, text=True, timeout=120, env=env, check=False)


def _assert_one_line_error(rc: int, out: str, err: str, tmp_path: Path, *words: str) -> str:
    assert rc == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) < 5 and len(out.splitlines()) < 5, err[:2000]
    assert "Traceback" not in err
    line = lines[-1]
    assert line.startswith("twin: error: ")
    for word in words:
        assert word in line, line
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
    return line


def test_the_cell_copy_loads_from_another_folder(tmp_path):
    path = _variant(tmp_path, OPTION, OPTION, "cell.xml")
    model = load_cell_model(path)
    assert model.opt.timestep == pytest.approx(0.0025)


@pytest.mark.parametrize("value", ["0", "-0.001", "0.1", "1e-9"])
def test_a_bad_timestep_is_one_line_naming_the_file_and_field(tmp_path, monkeypatch, capfd, value):
    path = _variant(tmp_path, OPTION, f'<option timestep="{value}" integrator="implicitfast">')
    monkeypatch.chdir(tmp_path)
    rc = cli.main(["cycle", "--mjcf", str(path)])
    out, err = capfd.readouterr()
    line = _assert_one_line_error(rc, out, err, tmp_path, str(path), "timestep", f"{MAX_TIMESTEP_S:g}")
    assert "0.0025 s" in line


@pytest.mark.parametrize("value", ["0 0 1e30", "0 0 -200", "0 nan -9.81"])
def test_a_bad_gravity_is_refused_at_load(tmp_path, monkeypatch, capfd, value):
    path = _variant(tmp_path, OPTION, f'<option timestep="0.0025" gravity="{value}" integrator="implicitfast">')
    monkeypatch.chdir(tmp_path)
    rc = cli.main(["cycle", "--mjcf", str(path)])
    out, err = capfd.readouterr()
    _assert_one_line_error(rc, out, err, tmp_path, str(path), "gravity", "100")


def test_huge_gravity_in_a_subprocess_floods_nothing(tmp_path):
    path = _variant(tmp_path, OPTION, '<option timestep="0.0025" gravity="0 0 1e30" integrator="implicitfast">')
    proc = _run_cli(tmp_path, path)
    _assert_one_line_error(proc.returncode, proc.stdout, proc.stderr, tmp_path, "gravity")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.xml"]


@pytest.mark.parametrize("old, new, field", [
    (BASE_MASS, 'mass="nan" diaginertia', "mass"),
    (SERVO, SERVO.replace('gainprm="2000"', 'gainprm="nan"'), "gainprm"),
    ('joint="ur5e_elbow_joint" biasprm="0 -2000 -42.7009"', 'joint="ur5e_elbow_joint" biasprm="0 -2000 -inf"',
     "biasprm"),
])
def test_non_finite_masses_and_gains_are_refused_by_name(tmp_path, monkeypatch, capfd, old, new, field):
    path = _variant(tmp_path, old, new)
    monkeypatch.chdir(tmp_path)
    rc = cli.main(["cycle", "--mjcf", str(path)])
    out, err = capfd.readouterr()
    _assert_one_line_error(rc, out, err, tmp_path, str(path), field)


def test_an_unstable_simulation_is_one_line_and_no_log_file(tmp_path):
    # a servo gain of 1e9 with no force limit (the actuators keep their own biasprm): it
    # compiles and is finite, so the load checks pass, and the first steps blow up
    huge = '<general forcerange="-1e30 1e30" gainprm="1e9" biasprm="0 -1e9"/>'
    path = _variant(tmp_path, SERVO, huge)
    proc = _run_cli(tmp_path, path)
    line = _assert_one_line_error(proc.returncode, proc.stdout, proc.stderr, tmp_path,
                                  "became unstable at t = ", "MuJoCo: Nan, Inf or huge value",
                                  "check its timestep, gravity, masses and gains", str(path))
    assert "WARNING" not in proc.stderr + proc.stdout, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.xml"]


def test_an_unstable_simulation_through_the_api_raises_twin_error(tmp_path, monkeypatch):
    from twin.robot.physics import PhysicsCell

    huge = '<general forcerange="-1e30 1e30" gainprm="1e9" biasprm="0 -1e9"/>'
    path = _variant(tmp_path, SERVO, huge)
    monkeypatch.chdir(tmp_path)
    cell = PhysicsCell(path)
    with pytest.raises(TwinError, match="became unstable") as err:
        cell.run_cycle(1.0, np.random.default_rng(0), 0)
    assert "\n" not in str(err.value)
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


# --- profile: no absurd durations ----------------------------------------------------------------


def _path(knots) -> JointPath:
    return JointPath("test move", np.asarray(knots, dtype=float), 1.0, 0.0)


@pytest.mark.parametrize("total_s", [math.nan, math.inf, -1.0, MAX_MOVE_S * 2, 1e30])
def test_sample_refuses_an_absurd_duration_before_allocating(total_s):
    with pytest.raises(TwinError, match="test move"):
        sample(_path([[0] * 6, [1] * 6]), total_s, 0.01)


def test_sample_refuses_a_bad_step():
    for dt in (0.0, -0.01, math.nan):
        with pytest.raises(TwinError, match="test move"):
            sample(_path([[0] * 6, [1] * 6]), 1.0, dt)


def test_duration_refuses_broken_paths_and_limits():
    with pytest.raises(TwinError, match="nan s"):
        duration(_path([[0] * 6, [math.nan] * 6]), 1.0, math.pi, 8.0)
    with pytest.raises(TwinError, match="an hour"):
        duration(_path([[0] * 6, [1e30] * 6]), 1.0, math.pi, 8.0)
    assert duration(_path([[0] * 6, [1] * 6]), 1.0, math.pi, 8.0) == pytest.approx(1.0)


# --- render: one working day at most, and a notice of a long pre-roll ----------------------------


def test_a_clip_must_end_within_one_working_day():
    day_s = 3 * 8 * 3600.0
    assert check_clip(1.0, 5, 1.0, 86000.0, day_s) == 5
    with pytest.raises(TwinError, match="1 working day") as err:
        check_clip(1.0, 5, 1000.0, 86000.0, day_s)
    assert "86400" in str(err.value) and "\n" not in str(err.value)
    with pytest.raises(TwinError, match="--start"):
        check_clip(1.0, 5, 1.0, 2 * day_s, day_s)


def test_the_preroll_notice_is_one_line_with_an_estimate(capsys):
    _preroll_notice(86000.0)
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    minutes = round(86000.0 / PREROLL_RATE / 60.0)
    assert err.startswith(f"twin: rendering from line time 86000 s: about {minutes} min of physics")
