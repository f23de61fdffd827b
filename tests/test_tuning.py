"""`twin tune feedback`: a grid search of the feedback controller's gains on training seeds,
written as a controller folder that any command takes as a policy; `feedback-tuned` is the
shipped one."""

import csv

import pytest

from twin.config import PAPER_CONFIG, REALISTIC_CONFIG, load_config
from twin.experiments import tuning
from twin.control.registry import make_controller
from twin.errors import TwinError


@pytest.mark.ray
def test_tuning_picks_the_cheapest_point_and_the_folder_is_a_controller(tmp_path, monkeypatch) -> None:
    from twin.robot.backends import cycle_table

    monkeypatch.setattr(tuning, "GRID", {"buffer_target": (1.0, 6.0), "buffer_gain": (0.08,), "ct_filter": (0.3,)})
    cfg = load_config(PAPER_CONFIG, {"human": {"variability_cv": 0.1}})
    result = tuning.tune_feedback(cfg, tmp_path / "tuned", seeds=1, weeks=1, progress=False)
    rows = list(csv.DictReader(open(tmp_path / "tuned" / "tuning.csv", encoding="utf-8")))
    assert len(rows) == 2 == result["points"]
    cheapest = min(rows, key=lambda r: float(r["cost_per_good_product"]))
    assert result["best"]["buffer_target"] == float(cheapest["buffer_target"])
    controller = make_controller(str(tmp_path / "tuned"), cfg, cycle_table(cfg))
    assert controller._fb.buffer_target == result["best"]["buffer_target"]
    with pytest.raises(TwinError, match="already holds a tuned controller"):
        tuning.tune_feedback(cfg, tmp_path / "tuned", seeds=1, weeks=1, progress=False)


def test_the_shipped_tuned_controller_loads_by_name() -> None:
    from twin.robot.backends import cycle_table

    cfg = load_config(REALISTIC_CONFIG)
    controller = make_controller("feedback-tuned", cfg, cycle_table(cfg))
    assert controller.name == "feedback-tuned"
    shipped = load_config(overrides={"feedback": {"buffer_target": controller._fb.buffer_target}})
    assert shipped.feedback.buffer_target in tuning.GRID["buffer_target"]


def test_a_broken_tuned_controller_is_one_line(tmp_path) -> None:
    from twin.robot.backends import cycle_table

    folder = tmp_path / "bad"
    folder.mkdir()
    (folder / "controller.toml").write_text('kind = "feedback"\n[feedback]\nbuffer_gain = -1.0\n')
    cfg = load_config(PAPER_CONFIG)
    with pytest.raises(TwinError, match="buffer_gain") as err:
        make_controller(str(folder), cfg, cycle_table(cfg))
    assert "\n" not in str(err.value)
    (folder / "controller.toml").write_text("not toml [")
    with pytest.raises(TwinError, match="does not load"):
        make_controller(str(folder), cfg, cycle_table(cfg))
