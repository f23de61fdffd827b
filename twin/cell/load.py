"""Load a cell MJCF and check that it has every element the twin uses."""

from __future__ import annotations

from pathlib import Path

import mujoco

from twin.cell import names
from twin.cell.compose import CELL_XML, POOL_SIZE
from twin.errors import TwinError

__all__ = ["load_cell_model", "required_names", "buffer_slot_count"]


def required_names() -> dict[mujoco.mjtObj, list[str]]:
    """Every named element the routine and backends look up, by object type."""
    sites = [
        names.BASE_SITE, names.FLANGE_SITE, names.TCP_SITE, names.HOME_SITE,
        names.INFEED_SITE, names.STOCKPILE_SITE, names.JIG_SITE, names.GLUE_START_SITE,
        names.GLUE_END_SITE, names.CURE_SITE, names.HUMAN_WORK_SITE,
    ] + [names.buffer_slot_site(k) for k in range(names.BUFFER_SLOTS)]
    bodies = [names.pool_prefix(k) + n for k in range(POOL_SIZE) for n in (names.HOUSING, names.CAP)]
    return {
        mujoco.mjtObj.mjOBJ_SITE: sites,
        mujoco.mjtObj.mjOBJ_JOINT: list(names.ARM_JOINTS),
        mujoco.mjtObj.mjOBJ_ACTUATOR: list(names.ARM_ACTUATORS) + [names.SUCTION_ACTUATOR],
        mujoco.mjtObj.mjOBJ_BODY: bodies,
        mujoco.mjtObj.mjOBJ_EQUALITY: [names.pool_prefix(k) + names.JOIN for k in range(POOL_SIZE)],
        mujoco.mjtObj.mjOBJ_CAMERA: list(names.CAMERAS),
    }


def load_cell_model(path: str | Path = CELL_XML) -> mujoco.MjModel:
    """Compile the cell MJCF at ``path``.

    Raises:
        TwinError: the file is missing, does not compile, or lacks an element the
            twin needs (the message names it).
    """
    path = Path(path)
    if not path.is_file():
        raise TwinError(f"MJCF file {path} not found; pass the path of a cell scene such as {CELL_XML}")
    try:
        model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        detail = " ".join(str(exc).split())
        raise TwinError(f"MJCF file {path} does not compile: {detail}") from None
    for obj, wanted in required_names().items():
        for name in wanted:
            if mujoco.mj_name2id(model, obj, name) < 0:
                kind = obj.name.removeprefix("mjOBJ_").lower()
                raise TwinError(
                    f"MJCF file {path} has no {kind} named {name!r}, which the twin needs; "
                    "compose the cell with `twin build-cell` or add the element"
                )
    return model


def buffer_slot_count(model: mujoco.MjModel) -> int:
    """Buffer slot sites ``buffer_slot_0 .. buffer_slot_{n-1}`` the model has, counted from 0."""
    n = 0
    while mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, names.buffer_slot_site(n)) >= 0:
        n += 1
    return n
