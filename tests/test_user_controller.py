"""A user's own controller class, named ``module:Class`` and never registered: serially, in a
fresh process with its folder on PYTHONPATH, and on Ray workers, which get the spec string
and the folder, not a registry entry."""

import json
import textwrap

import pytest

from twin.config import PAPER_CONFIG, load_config
from twin.errors import TwinError

from helpers import one_line_error, run_twin, spawn_twin

MODULE = textwrap.dedent('''
    class HalfwayController:
        """Holds the speed factor halfway between 1 and the fastest allowed."""

        def __init__(self, cfg, cycle_times):
            self.sf = 0.5 * (1.0 + cfg.robot.speed_max)
            self.edge = cycle_times.window_edge_sf
            self.name = "halfway"

        def reset(self):
            pass

        def __call__(self, observation):
            return self.sf


    class Broken:
        def __init__(self, cfg, cycle_times):
            pass

        def reset(self):
            pass

        def __call__(self, observation):
            return float("nan")
''')


@pytest.fixture
def user_module(tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    (folder / "twin_user_ctl.py").write_text(MODULE)
    return folder


def test_a_user_class_on_pythonpath_evaluates_in_a_fresh_process(user_module) -> None:
    proc = spawn_twin("evaluate", "--config", PAPER_CONFIG, "--policy", "twin_user_ctl:HalfwayController",
                      "--weeks", "1", "--json", env={"PYTHONPATH": str(user_module)}, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(proc.stdout)
    mine = result["policies"]["twin_user_ctl:HalfwayController"]["totals"]
    assert mine["products"] > result["policies"]["static"]["totals"]["products"]  # SF 1.25 beats SF 1


@pytest.mark.ray
def test_a_user_class_evaluates_on_ray_workers_as_in_this_process(user_module, monkeypatch) -> None:
    from twin.experiments.evaluate import evaluate_seeds

    monkeypatch.syspath_prepend(str(user_module))  # here only: Ray's workers started without it
    cfg = load_config(PAPER_CONFIG, {"human": {"variability_cv": 0.1}, "line": {"shift_hours": 2.0}})  # short days
    spec = "twin_user_ctl:HalfwayController"
    fanned = evaluate_seeds(cfg, "calibrated", [spec], seeds=2, weeks=1, progress=False, reference="static")
    serial = evaluate_seeds(cfg, "calibrated", [spec], seeds=2, weeks=1, progress=False, reference="static",
                            serial=True)
    assert fanned == serial
    assert fanned["paired"][spec]["good_products"]["mean"] > 0


def test_bad_user_classes_are_one_line_errors(user_module, monkeypatch) -> None:
    import numpy as np

    from twin.control.registry import make_controller
    from twin.line import Line
    from twin.robot.backends import CalibratedBackend, cycle_table

    monkeypatch.syspath_prepend(str(user_module))
    cfg = load_config(PAPER_CONFIG)
    table = cycle_table(cfg)
    broken = make_controller("twin_user_ctl:Broken", cfg, table)
    with pytest.raises(TwinError, match="returned the speed factor nan"):
        Line(cfg, CalibratedBackend(cfg, table=table), np.random.default_rng(0), days=1).run(broken)
    one_line_error(run_twin("evaluate", "--config", PAPER_CONFIG, "--policy", "twin_user_ctl:Broken", "--weeks",
                            "1"), "returned the speed factor nan", "0.5 .. 1.5")
    one_line_error(run_twin("evaluate", "--config", PAPER_CONFIG, "--policy", "no_such_module_xyz:Ctl"),
                   "no module named 'no_such_module_xyz'", "PYTHONPATH")
    one_line_error(run_twin("evaluate", "--config", PAPER_CONFIG, "--policy", "twin_user_ctl:Missing"),
                   "has no class 'Missing'")


def test_a_user_class_runs_in_twin_simulate(user_module, monkeypatch) -> None:
    monkeypatch.syspath_prepend(str(user_module))
    out = json.loads(run_twin("simulate", "--config", PAPER_CONFIG, "--policy", "twin_user_ctl:HalfwayController",
                              "--days", "1", "--json", check=True).stdout)
    static = json.loads(run_twin("simulate", "--config", PAPER_CONFIG, "--days", "1", "--json", check=True).stdout)
    assert out["totals"]["products"] > static["totals"]["products"]  # its SF 1.25 beats the static SF 1
