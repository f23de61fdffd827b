"""The catalogue of robots and tools a cell file chooses from, by name.

A catalogue entry is a folder under ``assets/mjcf/`` holding the component's MJCF and a
``robot.toml`` (an arm) or ``tool.toml`` (an end effector) with what the code asks of it:
element names, joint limits and speeds, payload, drive sizes, the Denavit-Hartenberg table,
each number with its source. The code asks the entry for its joint count; nothing assumes
six, so a seven-axis arm is a new entry, not a rewrite.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from twin.errors import TwinError
from twin.schema import Source, build, read_toml

__all__ = ["ASSETS", "RobotSpec", "ToolSpec", "DHTable", "Drives", "LinkTable", "Stopping", "robot", "tool", "robots", "tools"]

ASSETS = Path(__file__).resolve().parents[2] / "assets" / "mjcf"
"""The component folders: one per robot, tool, part or scene."""


@dataclass(frozen=True)
class DHTable:
    """Standard (distal) Denavit-Hartenberg parameters, T_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i),
    and the links' masses and centres of mass (each in its DH frame i); one entry per joint."""

    d_m: tuple[float, ...]
    a_m: tuple[float, ...]
    alpha_rad: tuple[float, ...]
    masses_kg: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 1000.0})
    com_m: tuple[tuple[float, ...], ...] = ()


@dataclass(frozen=True)
class Drives:
    """The joint drives of the energy model (:mod:`twin.robot.energy`), one entry per joint
    (the friction and electronics may be left empty: none)."""

    gear_ratio: tuple[float, ...] = field(metadata={"gt": 0.0, "max": 1e4})
    torque_constant_nm_per_a: tuple[float, ...] = field(metadata={"gt": 0.0, "max": 100.0})
    winding_resistance_ohm: tuple[float, ...] = field(metadata={"min": 0.0, "max": 1000.0})
    viscous_friction_nm_s_per_rad: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 1e4})
    """f_v: the joint's viscous friction, joint side [N m s/rad]."""
    coulomb_friction_nm: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 1e4})
    """f_c: the joint's Coulomb friction, joint side [N m]."""
    electronics_w: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 1e4})
    """The joint's electronics (drive, encoders, safety) with its brake released [W]."""
    controller_w: float = field(default=0.0, metadata={"min": 0.0, "max": 1e5})
    """The controller (control box, safety system, teach pendant) [W]."""

    @property
    def always_on_w(self) -> float:
        """The always-on power [W]: the controller plus each joint's electronics, brakes released."""
        return float(self.controller_w + sum(self.electronics_w))


@dataclass(frozen=True)
class Stopping:
    """``[stopping]``: how the arm stops in a protective stop, as its maker publishes it: per joint,
    the stopping time at a reference joint speed (fully extended, at full payload), and the
    safety system's reaction before braking begins. Speed and separation monitoring
    (:mod:`twin.robot.ssm`) brakes each joint at no more than ``reference_speed / stop_time``, so a
    joint at the reference speed stops in its published time (and, braking at that constant
    rate, travels half its speed times that time: at least the published distance wherever that
    is below it, which the entries' tests check). Empty where the maker publishes none: the
    config's ``[safety] stop_deceleration_m_s2`` must then be given."""

    reaction_s: float = field(default=0.0, metadata={"min": 0.0, "max": 10.0})
    """From the safety processor's detection of a stop event to the start of braking [s]."""
    stop_time_s: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 100.0})
    """Per joint, base first: the stopping time from :attr:`reference_speed_deg_s` [s]."""
    stop_distance_rad: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 100.0})
    """Per joint: the published stopping distance from the reference speed [rad] (documentation
    and the entries' tests; the monitor brakes by the time)."""
    reference_speed_deg_s: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 3600.0})
    """Per joint: the joint speed the stop was measured from [deg/s]."""

    @property
    def deceleration_rad_s2(self) -> tuple[float, ...]:
        """Per joint, the braking deceleration the monitor counts on [rad/s^2]: the lower of the
        reference speed over the stop time and its square over twice the stop distance, so that
        braking at it from the reference speed takes at least the published time and distance."""
        out = []
        for j, (v, t) in enumerate(zip(self.reference_speed_deg_s, self.stop_time_s)):
            w = math.radians(v)
            a = w / t
            if j < len(self.stop_distance_rad) and self.stop_distance_rad[j] > 0.0:
                a = min(a, w * w / (2.0 * self.stop_distance_rad[j]))
            out.append(a)
        return tuple(out)


@dataclass(frozen=True)
class LinkTable:
    """``[links]``: what a generated arm MJCF (:mod:`twin.cell.arm_mjcf`) gives each joint and
    its position servo, one entry per joint; empty for an arm whose MJCF is written by hand."""

    range_deg: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 720.0})
    """The joint's range, +- [deg]."""
    torque_nm: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 1e5})
    """The servo's force limit [N m]."""
    kp_nm_per_rad: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 1e7})
    armature_kg_m2: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 100.0})
    damping_nm_s_per_rad: tuple[float, ...] = field(default=(), metadata={"min": 0.0, "max": 1e4})
    link_radius_m: tuple[float, ...] = field(default=(), metadata={"gt": 0.0, "max": 1.0})
    """Each link's cylinder: its visual geoms and its rotational inertia."""


@dataclass(frozen=True)
class RobotSpec:
    """An arm of the catalogue (``assets/mjcf/<name>/robot.toml``)."""

    name: str
    """Catalogue name; the arm's elements get the prefix ``<name>_`` in a cell."""
    maker: str
    mjcf: str
    """The arm's MJCF, relative to its folder."""
    root_body: str
    """The body attached at the cell's mount."""
    base_site: str
    """DH frame 0."""
    flange_site: str
    """Where the tool is attached."""
    axes: tuple[str, ...]
    """One per joint, base to flange: joint ``<axis>_joint``, position servo ``<axis>``."""
    home_deg: tuple[float, ...]
    """The home posture [deg]: the IK's seed, facing the target."""
    v_max_deg_s: tuple[float, ...] = field(metadata={"gt": 0.0, "max": 3600.0})
    """Joint speed limits [deg/s], enforced by the trajectory timing."""
    a_max_rad_s2: tuple[float, ...] = field(metadata={"gt": 0.0, "max": 1000.0})
    """Joint acceleration limits [rad/s^2]."""
    payload_kg: float = field(metadata={"gt": 0.0, "max": 1000.0})
    reach_m: float = field(metadata={"gt": 0.0, "max": 10.0})
    tcp_v_max_m_s: float = field(default=1.0, metadata={"gt": 0.0, "max": 10.0})
    """The TCP speed a program's linear move may ask for [m/s]: UR's e-Series datasheets give
    "typical TCP speed 1 m/s" for the UR3e, UR5e, UR10e and UR16e alike."""
    dh: DHTable = field(default_factory=lambda: DHTable((), (), ()))
    drives: Drives = field(default_factory=lambda: Drives((), (), ()))
    links: LinkTable = field(default_factory=LinkTable)
    """Present when the arm's MJCF is generated from this entry (:attr:`generated`)."""
    stopping: Stopping = field(default_factory=Stopping)
    """The arm's published stopping data (:class:`Stopping`), for speed and separation monitoring."""
    folder: str = ""
    """The entry's folder (filled in by :func:`robot`)."""

    @property
    def n_joints(self) -> int:
        return len(self.axes)

    @property
    def prefix(self) -> str:
        """The prefix of the arm's elements in a cell: ``ur5e_``."""
        return f"{self.name}_"

    @property
    def joints(self) -> tuple[str, ...]:
        """The joints' names in a cell, base to flange (``ur5e_shoulder_pan_joint`` ...)."""
        return tuple(f"{self.prefix}{axis}_joint" for axis in self.axes)

    @property
    def actuators(self) -> tuple[str, ...]:
        """The servos' names in a cell, base to flange (``ur5e_shoulder_pan`` ...)."""
        return tuple(self.prefix + axis for axis in self.axes)

    @property
    def v_max_rad_s(self) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.v_max_deg_s)

    @property
    def home_rad(self) -> tuple[float, ...]:
        return tuple(math.radians(v) for v in self.home_deg)

    @property
    def mjcf_path(self) -> Path:
        return Path(self.folder) / self.mjcf

    @property
    def generated(self) -> bool:
        """Whether the arm's MJCF is generated from this entry (it has a ``[links]`` table)."""
        return bool(self.links.range_deg)


@dataclass(frozen=True)
class ToolSpec:
    """An end effector of the catalogue (``assets/mjcf/<name>/tool.toml``)."""

    name: str
    kind: str = field(metadata={"choices": ("vacuum",)})
    """``vacuum``: holds a part by suction on one face. A fingered gripper is the seam left open."""
    mjcf: str
    root_body: str
    tcp_site: str
    actuator: str
    """The actuator whose control is the hold command, 0 (open) .. 1 (full)."""
    hold_force_n: float = field(metadata={"gt": 0.0, "max": 1e5})
    """The hold at full command [N]: the heaviest part the tool can carry weighs less."""
    mass_kg: float = field(metadata={"min": 0.0, "max": 100.0})
    friction: float = field(default=0.5, metadata={"gt": 0.0, "max": 2.0})
    """The friction coefficient between the pad and a part, for the sizing rule's shear
    (:mod:`twin.robot.grip`; Schmalz: 0.5 on dry wood, metal, glass and stone)."""
    safety_factor: float = field(default=1.5, metadata={"min": 1.0, "max": 10.0})
    """The safety factor S ``twin cell check`` sizes the hold with (Schmalz: at least 1.5 for smooth,
    dense parts, 2 or more for porous, rough or oily ones); the physics lets go at S = 1."""
    folder: str = ""

    @property
    def prefix(self) -> str:
        return "gripper_"

    @property
    def mjcf_path(self) -> Path:
        return Path(self.folder) / self.mjcf


def _entries(kind: str) -> dict[str, Path]:
    return {p.parent.name: p for p in sorted(ASSETS.glob(f"*/{kind}.toml"))}


def robots() -> tuple[str, ...]:
    """The catalogue's arms, by name."""
    return tuple(sorted(_entries("robot")))


def tools() -> tuple[str, ...]:
    """The catalogue's tools, by name (a tool's name may differ from its folder's)."""
    return tuple(sorted(_load_tool(p).name for p in _entries("tool").values()))


def _check_lengths(spec: RobotSpec, path: Path) -> None:
    n = spec.n_joints
    if n < 1:
        raise TwinError(f"robot {path}: axes must name at least one joint")
    for key in ("home_deg", "v_max_deg_s", "a_max_rad_s2"):
        if len(getattr(spec, key)) != n:
            raise TwinError(f"robot {path}: {key} must have one entry per joint ({n}), got {len(getattr(spec, key))}")
    for key in ("gear_ratio", "torque_constant_nm_per_a", "winding_resistance_ohm"):
        if len(getattr(spec.drives, key)) != n:
            raise TwinError(f"robot {path}: drives.{key} must have one entry per joint ({n})")
    for key in ("viscous_friction_nm_s_per_rad", "coulomb_friction_nm", "electronics_w"):
        if getattr(spec.drives, key) and len(getattr(spec.drives, key)) != n:
            raise TwinError(f"robot {path}: drives.{key} must have one entry per joint ({n}), or none")
    for key in ("d_m", "a_m", "alpha_rad", "masses_kg"):
        if getattr(spec.dh, key) and len(getattr(spec.dh, key)) != n:
            raise TwinError(f"robot {path}: dh.{key} must have one entry per joint ({n})")
    for key in ("stop_time_s", "stop_distance_rad", "reference_speed_deg_s"):
        if getattr(spec.stopping, key) and len(getattr(spec.stopping, key)) != n:
            raise TwinError(f"robot {path}: stopping.{key} must have one entry per joint ({n}), or none")
    if bool(spec.stopping.stop_time_s) != bool(spec.stopping.reference_speed_deg_s):
        raise TwinError(f"robot {path}: stopping.stop_time_s and stopping.reference_speed_deg_s come together; "
                        "give both or neither")


@lru_cache(maxsize=None)
def _read_entry(path: Path, kind: str, what: str) -> dict:
    """A catalogue entry's TOML, held to the cell file's character rule (no control or
    bidirectional characters in any key or string: :func:`twin.cell.spec.check_characters`)."""
    from twin.cell.text import check_characters

    data = read_toml(path, kind, what)
    check_characters(data, Source(str(path), kind=kind))
    return data


def _load_robot(path: Path) -> RobotSpec:
    spec = build(RobotSpec, _read_entry(path, "robot", "the cell's [robot] model"), Source(str(path), kind="robot"))
    spec = RobotSpec(**{**spec.__dict__, "folder": str(path.parent)})
    _check_lengths(spec, path)
    if spec.name != path.parent.name:
        raise TwinError(f"robot {path}: name must be its folder's, {path.parent.name!r}, got {spec.name!r}")
    return spec


@lru_cache(maxsize=None)
def _load_tool(path: Path) -> ToolSpec:
    spec = build(ToolSpec, _read_entry(path, "tool", "the cell's [tool] model"), Source(str(path), kind="tool"))
    return ToolSpec(**{**spec.__dict__, "folder": str(path.parent)})


def robot(name: str, relative_to: str | Path | None = None) -> RobotSpec:
    """The catalogue's arm ``name`` (a one-line error listing the catalogue if there is none);
    a ``name`` with a ``/`` is an arm's folder of its own (a ``robot.toml`` and its MJCF),
    relative to ``relative_to`` (a cell's folder), outside the shipped catalogue."""
    if "/" in name:
        folder = Path(name) if relative_to is None else Path(relative_to) / name
        path = (folder / "robot.toml").resolve()
        if not path.is_file():
            raise TwinError(f"robot {name!r}: no robot.toml in {folder}; give a catalogue arm "
                            f"({', '.join(robots())}) or a folder holding a robot.toml")
        return _load_robot(path)
    entries = _entries("robot")
    if name not in entries:
        raise TwinError(f"no robot {name!r} in the catalogue; choose one of {', '.join(sorted(entries))} "
                        f"(assets/mjcf/<name>/robot.toml)")
    return _load_robot(entries[name])


def tool(name: str) -> ToolSpec:
    """The catalogue's tool ``name``."""
    found = {_load_tool(p).name: p for p in _entries("tool").values()}
    if name not in found:
        raise TwinError(f"no tool {name!r} in the catalogue; choose one of {', '.join(sorted(found))} "
                        f"(assets/mjcf/<name>/tool.toml)")
    return _load_tool(found[name])
