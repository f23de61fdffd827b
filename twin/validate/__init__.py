"""Validation of the twin against a real line's logs, and calibration to them."""

from __future__ import annotations

from twin.config import TwinConfig
from twin.errors import TwinError

__all__ = ["robot_time_model", "safety_slowdown", "parse_station_map"]


def robot_time_model(cfg: TwinConfig):
    """(RobotTimeModel, the table's time scale): the exact table for the config's
    motion parameters if it is on disk, else the default one rescaled; both for the
    config's drive model and process window (``[energy]``, ``[process]``: the table's
    energies and scrap depend on them; its powers and efficiency are applied when sampling).
    With a safety mode on, the model carries the swept safety slowdown
    (:func:`safety_slowdown`), never swept here."""
    from twin.config import config_cell
    from twin.motion.params import MotionParams
    from twin.robot.backends import motion_params
    from twin.robot.table import CycleTable
    from twin.validate.replay import RobotTimeModel

    cell = config_cell(cfg)
    params = motion_params(cfg, cell)
    model = {"energy": cfg.energy, "process": cfg.process}
    slowdown, slowdown_scale, note = safety_slowdown(cfg)
    safety = {"slowdown": slowdown, "slowdown_time_scale": slowdown_scale, "safety_note": note}
    if CycleTable.path_for(CycleTable.key_for(cell, params, **model)).is_file():
        return (RobotTimeModel(CycleTable.load_or_build(cell, params, **model), params.time_scale, cfg, **safety),
                params.time_scale)
    base = MotionParams.of(cell)
    table = CycleTable.load_or_build(cell, base, **model)
    return RobotTimeModel(table, base.time_scale, cfg, **safety), base.time_scale


def safety_slowdown(cfg: TwinConfig):
    """(the swept safety slowdown, the time scale it was swept at, a note or None) for the
    config, from disk only (a validation never sweeps): the exact table if it is there
    (the physics' or the kinematic replay's), else the one of the cell's own time scale
    (a calibrated config's table; :class:`twin.validate.replay.ScaledSlowdown` reads it
    for the config's scale); with neither, or with ``safety.mode = "off"``, None (the note
    says what the replay then leaves out)."""
    import dataclasses

    from twin.config import config_cell
    from twin.motion.params import MotionParams
    from twin.robot.backends import motion_params
    from twin.robot.slowdown import METHODS, SlowdownTable

    if cfg.safety.mode == "off":
        return None, None, None
    cell = config_cell(cfg)
    own = motion_params(cfg, cell).time_scale
    base = MotionParams.of(cell).time_scale
    for scale in dict.fromkeys((own, base)):
        c = cfg if scale == own else dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, time_scale=scale))
        for method in METHODS:
            if SlowdownTable.path_for(SlowdownTable.key_for(c, cell=cell, method=method)).is_file():
                return SlowdownTable.load_or_build(c, cell=cell, method=method), scale, None
    return None, None, (f"safety: no swept slowdown table on disk for safety.mode = {cfg.safety.mode!r} in this "
                        "cell; the replay leaves out the arm's slowdowns and protective stops and the operator's "
                        "waits for the arm (`twin simulate` with this config sweeps the table)")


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
