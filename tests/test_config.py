"""Config: data, not code, and every mistake a clear one-line error."""


import pytest

from twin.config import config_to_toml, load_config
from twin.errors import TwinError
from twin.motion.routine import MotionParams

from helpers import run_twin


def _write(tmp_path, text):
    path = tmp_path / "cfg.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    "text, message",
    [
        ('[line]\nbuffer_capacity = "ten"\n', "line.buffer_capacity must be an integer, got 'ten'"),
        ("[line]\nbufer_capacity = 10\n", "line.bufer_capacity is not a known key"),
        ("[robot]\ncure_s = -3.0\n", "robot.cure_s must be at least 0"),
        ("[robot]\nct_variability = -0.01\n", "robot.ct_variability must be at least 0"),
        ("[robot]\nct_variability = 0.7\n", "robot.ct_variability must be at most 0.5"),
        ("[robot]\nct_variability = nan\n", "robot.ct_variability must be finite"),
        ("[line]\nshift_hours = -8\n", "line.shift_hours must be greater than 0"),
        ("operators = []\n", "operators is empty"),
        ("[[operators]]\nid = 1\nbase_ct_s = 40\n", "line.shift_order names operator 2"),
        ("[line]\nshift_order = \"111\"\n[[operators]]\nid = 1\nshift_modifiers = [1.0, 1.0]\n",
         "operators[0].shift_modifiers has 2 entries for the day's 3 shifts (am, midday, pm)"),
        ("[line\n", "not valid TOML"),
        ('[human]\nfatigue_model = "tired"\n', "human.fatigue_model must be one of linear, recovery"),
        ("[robot]\nspeed_min = 2.0\nspeed_max = 1.0\n", "robot.speed_min (2.0) is above robot.speed_max"),
        ("[line]\nshift_order = \"12\"\n", "line.shift_order ('12') names 2 operators for the day's 3 shifts (am, midday, pm)"),
    ],
)
def test_bad_configs_give_one_line_errors_naming_the_key(tmp_path, text, message):
    path = _write(tmp_path, text)
    with pytest.raises(TwinError) as err:
        load_config(path)
    assert message in str(err.value)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_missing_config_file(tmp_path):
    with pytest.raises(TwinError, match="not found"):
        load_config(tmp_path / "nope.toml")


def test_a_user_adds_an_operator_4_without_touching_python(tmp_path):
    path = _write(tmp_path, """
[line]
shift_order = "412"

[[operators]]
id = 1
base_ct_s = 40.0
[[operators]]
id = 2
base_ct_s = 45.0
[[operators]]
id = 4
name = "trainee"
base_ct_s = 60.0
fatigue_end = 1.3
shift_modifiers = [1.2, 1.1, 1.0]
weekday_modifiers = [1.1, 1.0, 1.0, 1.0, 1.0]
""")
    cfg = load_config(path)
    assert cfg.operator(4).base_ct_s == 60.0 and cfg.line.buffer_capacity == 10
    assert [op.id for op in cfg.operators] == [1, 2, 4]


def test_resolved_config_round_trips_through_toml(tmp_path):
    cfg = load_config(overrides={"line": {"target_per_hour": 80.0}})
    path = _write(tmp_path, config_to_toml(cfg))
    assert load_config(path) == cfg


def test_default_config_matches_the_motion_defaults():
    cfg, params = load_config(), MotionParams()
    assert cfg.robot.time_scale == params.time_scale
    assert cfg.robot.cure_s == params.cure_s


def test_cli_bad_config_is_one_line(tmp_path):
    path = _write(tmp_path, "[line]\nbuffer_capacity = -1\n")
    proc = run_twin("simulate", "--config", str(path))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "line.buffer_capacity must be at least 1" in proc.stderr
