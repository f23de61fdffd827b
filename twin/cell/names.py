"""Every model element name the code uses, in one place: the naming scheme, and a cell's names.

The scheme is the same for every cell: buffer slots ``buffer_slot_<k>``, pool products'
parts under ``pool<kk>_``, the arm under ``<robot>_`` and its tool under ``gripper_``, the
operator's bodies ``operator_*``, the cameras. :class:`CellNames` gives one cell's names
(its arm's joints and servos, its frames' sites, its parts). Code never refers to a model
element by index.
"""

from __future__ import annotations

from dataclasses import dataclass

from twin.cell.spec import BUFFER, HOME, HUMAN_WORK, OUTFEED, CellSpec

__all__ = ["buffer_slot_site", "pool_prefix", "CAMERAS", "SHARED_ZONE", "OPERATOR_PREFIX", "OPERATOR_HANDS",
           "CellNames", "cell_names"]

CAMERAS = ("overview", "closeup")
SHARED_ZONE = "shared_zone"
"""The box over the buffer that both the arm and the operator's hands enter (decor)."""
OPERATOR_PREFIX = "operator_"
OPERATOR_HANDS = ("operator_hand_l", "operator_hand_r")


def buffer_slot_site(slot: int) -> str:
    """Site name of buffer slot ``slot`` (0-based)."""
    return f"buffer_slot_{slot}"


def pool_prefix(index: int) -> str:
    """Prefix of product ``index`` of the recycled pool (its parts' bodies, joints and geoms, its welds)."""
    return f"pool{index:02d}_"


@dataclass(frozen=True)
class CellNames:
    """The element names of one cell's compiled model."""

    arm_prefix: str
    arm_joints: tuple[str, ...]
    """The arm's joints, base to flange."""
    arm_actuators: tuple[str, ...]
    """One position servo per joint, base to flange."""
    base_site: str
    """DH frame 0 of the arm."""
    flange_site: str
    tool_prefix: str
    tcp_site: str
    tool_actuator: str
    """The tool's hold command (suction)."""
    frame_sites: dict[str, str]
    """Routine frame -> site (the buffer's slots are :func:`buffer_slot_site`)."""
    parts: tuple[str, ...]
    """The product's parts, in body order; each is a body, free joint and geom name after its pool prefix."""
    base_part: str
    joins: tuple[str, ...]
    slots: int

    def site(self, frame: str) -> str:
        """The site of routine frame ``frame``."""
        return self.frame_sites[frame]


_CACHE: dict[tuple[str, str], CellNames] = {}


def _names(cell: CellSpec) -> CellNames:
    robot, tool = cell.arm(), cell.end_effector()
    frames = dict(cell.frames)
    for station in cell.station:
        frames.update({f: f for f in station.frames})
    if cell.human.table_m:
        frames.update({HUMAN_WORK: HUMAN_WORK, OUTFEED: OUTFEED})
    frames.setdefault(HOME, HOME)
    frames.pop(BUFFER, None)
    return CellNames(
        arm_prefix=robot.prefix, arm_joints=robot.joints, arm_actuators=robot.actuators,
        base_site=robot.prefix + robot.base_site, flange_site=robot.prefix + robot.flange_site,
        tool_prefix=tool.prefix, tcp_site=tool.prefix + tool.tcp_site, tool_actuator=tool.prefix + tool.actuator,
        frame_sites=frames, parts=cell.product.parts, base_part=cell.product.base,
        joins=tuple(j.name for j in cell.product.joins), slots=cell.buffer.slots,
    )


def cell_names(cell: CellSpec) -> CellNames:
    """The names of ``cell``'s elements in its compiled model (computed once per cell file)."""
    key = (cell.folder, cell.digest())
    if key not in _CACHE:
        _CACHE[key] = _names(cell)
    return _CACHE[key]
