"""Validation of the twin against a real line's logs, and calibration to them."""

from __future__ import annotations

from twin.config import TwinConfig
from twin.errors import TwinError

__all__ = ["robot_time_model", "parse_station_map"]


def robot_time_model(cfg: TwinConfig):
    """(RobotTimeModel, the table's time scale): the exact table for the config's
    motion parameters if it is on disk, else the default one rescaled; both for the
    config's drive model and process window (``[energy]``, ``[process]``: the table's
    energies and scrap depend on them; its powers and efficiency are applied when sampling)."""
    from twin.config import config_cell
    from twin.motion.params import MotionParams
    from twin.robot.backends import motion_params
    from twin.robot.table import CycleTable
    from twin.validate.replay import RobotTimeModel

    cell = config_cell(cfg)
    params = motion_params(cfg, cell)
    model = {"energy": cfg.energy, "process": cfg.process}
    if CycleTable.path_for(CycleTable.key_for(cell, params, **model)).is_file():
        return (RobotTimeModel(CycleTable.load_or_build(cell, params, **model), params.time_scale, cfg),
                params.time_scale)
    base = MotionParams.of(cell)
    table = CycleTable.load_or_build(cell, base, **model)
    return RobotTimeModel(table, base.time_scale, cfg), base.time_scale


def parse_station_map(text: str | None) -> dict[str, str]:
    """``robot=NAME,human=NAME`` -> {"robot": NAME, "human": NAME}; None (no flag): the
    default robot, human. An empty or blank string is refused (it names nothing)."""
    out = {"robot": "robot", "human": "human"}
    if text is None:
        return out
    if not text.strip():
        raise TwinError(f"--station-map must look like robot=NAME,human=NAME, got {text!r}")
    seen = set()
    for part in text.split(","):
        key, sep, value = part.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or key not in out or not value:
            raise TwinError(f"--station-map must look like robot=NAME,human=NAME, got {text!r}")
        if key in seen:
            raise TwinError(f"--station-map names {key} twice in {text!r}")
        seen.add(key)
        out[key] = value
    if out["robot"] == out["human"]:
        raise TwinError(f"--station-map maps robot and human to the same station {out['robot']!r}; "
                        "give each its own log station")
    return out
