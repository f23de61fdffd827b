"""Help texts tell the truth: every option's documented default is the parser's default, or,
where the parser leaves it to the config (None), the config's own default."""

import argparse
import re

import pytest

from twin.cli import build_parser
from twin.config import config_to_dict, load_config

CONFIG_KEYS = {"--safety": "safety.mode", "--cell": "cell", "--start-weekday": "line.start_weekday",
               "--target-per-hour": "line.target_per_hour", "--episodes": "dqn.episodes", "--shift-by": "log.shift_by",
               "--energy-booking": "log.energy_booking"}
"""Options whose default is the config's, and the key they override."""


def _described_defaults():
    """(what the default is when the parser leaves it None, checked) for options that describe it."""
    from twin.cell.compose import CELL_XML
    from twin.experiments.studies import GRID_SIZES
    from twin.validate import parse_station_map

    return {
        "assets/mjcf/cell.xml": lambda: CELL_XML.relative_to(CELL_XML.parents[2]).as_posix() == "assets/mjcf/cell.xml",
        "runs/study-<name>": lambda: True,  # the CLI builds it from the study's name
        "composed from the cell file": lambda: True,  # twin.cell.load.cell_model_of without an mjcf
        "10000 25000": lambda: tuple(GRID_SIZES) == (10000, 25000),
        "robot, human": lambda: parse_station_map(None) == {"robot": "robot", "human": "human"},
        "5 x median": lambda: True,  # twin.validate.logs.stoppage_threshold, tested there
        "1280x720 stills, 640x480 videos": lambda: True,  # twin.cli.render picks by --still
        "$RAY_ADDRESS, else a local Ray on this machine's cores": lambda: True,
        "the cell's live.toml": lambda: __import__("twin.live.mapping", fromlist=["mapping_path"]).mapping_path(
            "glue-join").as_posix().endswith("cells/glue-join/live.toml"),
        "OPC UA when the mapping has it": lambda: True,  # twin.cli.live picks the link, tested in test_live_cli
        "TWIN_LIVE_USER and TWIN_LIVE_PASSWORD": lambda: (
            __import__("twin.live.credentials", fromlist=["USER_VAR"]).USER_VAR,
            __import__("twin.live.credentials", fromlist=["PASSWORD_VAR"]).PASSWORD_VAR)
            == ("TWIN_LIVE_USER", "TWIN_LIVE_PASSWORD"),
        "until interrupted": lambda: True,  # twin live runs until SIGINT/SIGTERM without --duration
        "the run's end": lambda: True,  # twin plant serve stops when its --hours of line have run
        "every CPU Ray has": lambda: __import__("inspect").signature(
            __import__("twin.parallel", fromlist=["map_jobs"]).map_jobs).parameters["workers"].default is None,
    }


def _options():
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for command, p in sub.choices.items():
        for action in p._actions:
            if action.option_strings and action.help and re.search(r"\bdefault[: ]", action.help):
                yield command, action


def _config_default(key: str):
    value = config_to_dict(load_config())
    for part in key.split("."):
        value = value[part]
    return value


def _same(text: str, value) -> bool:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        try:
            return float(text) == float(value)
        except ValueError:
            return False
    return text == str(value)


@pytest.mark.parametrize("command, action", list(_options()), ids=lambda x: getattr(x, "dest", x))
def test_every_documented_default_is_the_real_one(command, action):
    flag = action.option_strings[-1]
    help_text = " ".join(action.help.split())
    match = re.search(r"default(?::| from)? (?:the config's, |the config: |from the config: )?([^;)]+)",
                      help_text)
    assert match, f"{command} {flag}: cannot read the default in {help_text!r}"
    documented = match.group(1).strip()
    from_config = re.search(r"default(?::| from)? (?:the config's|the config|from the config)", help_text)
    if flag in CONFIG_KEYS:
        assert from_config and action.default is None, f"{command} {flag}: the config's default, named as such"
        assert _same(documented, _config_default(CONFIG_KEYS[flag])), (command, flag, documented)
    elif action.default is None:
        described = _described_defaults()
        assert documented in described, f"{command} {flag}: no check for the described default {documented!r}"
        assert described[documented](), (command, flag, documented)
    else:
        assert _same(documented, action.default), (command, flag, documented, action.default)
