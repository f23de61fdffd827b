"""Compose the whole cell scene from its component MJCF files with ``MjSpec``.

``assets/mjcf/cell.xml`` is the output of :func:`compose_cell` and is committed,
so that the scene loads with plain ``mujoco.MjModel.from_xml_path``. Rebuild it
after editing a component with ``twin build-cell`` (a test fails while the
committed file is stale).

Composition:
  * ``workcell/workcell.xml``  - floor, tables, fixtures, buffer tray, cameras,
    lights; the ``names.BUFFER_SLOTS`` buffer slots (a site and a marker each) are
    generated from :data:`BUFFER_SLOT_0`, :data:`BUFFER_PITCH`,
    :data:`BUFFER_COLUMNS` and :data:`BUFFER_MARKER_HALF` / :data:`BUFFER_MARKER_Z`
    and put in where the file says ``<!-- @buffer_slots -->``;
  * ``ur5e/ur5e.xml``          - the arm, attached at the ``robot_mount`` site;
  * ``vacuum_gripper/vacuum_gripper.xml`` - the cup, attached at the arm's
    ``flange`` site (both by :func:`attach_arm_and_gripper`, which the IK's
    arm-only model uses too);
  * ``parts/product.xml``      - ``POOL_SIZE`` products (housing + cap + join
    weld), parked on the floor behind the cell and recycled cycle to cycle, so
    the model never changes size.
"""

from __future__ import annotations

from pathlib import Path

import mujoco

from twin.cell import names
from twin.errors import TwinError

__all__ = [
    "ASSETS",
    "CELL_XML",
    "POOL_SIZE",
    "PRODUCTS_IN_FLIGHT",
    "PARK_HOUSING",
    "BUFFER_COLUMNS",
    "BUFFER_SLOT_0",
    "BUFFER_PITCH",
    "BUFFER_MARKER_HALF",
    "BUFFER_MARKER_Z",
    "buffer_slot_positions",
    "attach_arm_and_gripper",
    "compose_cell",
    "cell_xml_text",
]

ASSETS = Path(__file__).resolve().parents[2] / "assets" / "mjcf"
CELL_XML = ASSETS / "cell.xml"

PRODUCTS_IN_FLIGHT = 2
"""Products outside the buffer at any one time: one in the robot cell (from the
pick on the infeed until it is placed in a slot) and one at the human station
(from the take until the operator finishes it)."""
POOL_SIZE = names.BUFFER_SLOTS + PRODUCTS_IN_FLIGHT
"""Products in the recycled pool: a full buffer plus :data:`PRODUCTS_IN_FLIGHT`
(10 + 2 = 12), so that a cycle always finds a parked product."""

PARK_HOUSING = ((-0.6, 0.95, 0.025), (0.1, 0.0, 0.0))
"""Parking spot of pool product 0's housing (x, y, z) [m] and the step per
index [m]; caps park 0.1 m further in +y. Parked parts rest on the floor."""

BUFFER_COLUMNS = 5
"""Slots per row of the buffer tray; ``names.BUFFER_SLOTS`` = 10 makes two rows."""
BUFFER_SLOT_0 = (-0.23, -0.45, 0.795)
"""Site of buffer slot 0 (x, y, z) [m]: the centre of a housing resting on the
tray (tray top 0.77 m + half the 50 mm housing). The project's own layout."""
BUFFER_PITCH = (0.09, -0.10)
"""Step from one slot to the next in a row (+x) and from row to row (-y) [m]."""
BUFFER_MARKER_HALF = (0.035, 0.035, 0.001)
"""Half sizes [m] of a slot's marker, a 70 mm square decor plate on the tray."""
BUFFER_MARKER_Z = 0.7705
"""Centre z [m] of a slot's marker."""
_BUFFER_PLACEHOLDER = "<!-- @buffer_slots -->"


def buffer_slot_positions() -> list[tuple[float, float, float]]:
    """Site positions (x, y, z) [m] of buffer slots 0 .. ``names.BUFFER_SLOTS`` - 1:
    row after row of :data:`BUFFER_COLUMNS`, from :data:`BUFFER_SLOT_0` by
    :data:`BUFFER_PITCH`."""
    (x0, y0, z), (dx, dy) = BUFFER_SLOT_0, BUFFER_PITCH
    return [
        (round(x0 + (k % BUFFER_COLUMNS) * dx, 6), round(y0 + (k // BUFFER_COLUMNS) * dy, 6), z)
        for k in range(names.BUFFER_SLOTS)
    ]


def _buffer_mjcf() -> str:
    """MJCF of the buffer slots: every slot's site, then every slot's marker."""
    size = " ".join(f"{v:g}" for v in BUFFER_MARKER_HALF)
    slots = buffer_slot_positions()
    sites = [
        f'<site name="{names.buffer_slot_site(k)}" pos="{x:g} {y:g} {z:g}"/>'
        for k, (x, y, z) in enumerate(slots)
    ]
    markers = [
        f'<geom type="box" size="{size}" pos="{x:g} {y:g} {BUFFER_MARKER_Z:g}" material="slot" class="decor"/>'
        for x, y, _z in slots
    ]
    return "\n    ".join(sites + markers)


def _workcell(assets: Path) -> mujoco.MjSpec:
    """``workcell.xml`` with the buffer slots put in at its placeholder.

    The slots go into the text, not onto the parsed spec: ``MjSpec`` only appends
    elements, which would put them after cell 2's table and site and so change the
    element order of the compiled model (and with it the calibrated table's key).
    """
    path = assets / "workcell" / "workcell.xml"
    text = path.read_text()
    if text.count(_BUFFER_PLACEHOLDER) != 1:
        raise TwinError(f"{path} must hold the placeholder {_BUFFER_PLACEHOLDER} exactly once")
    spec = mujoco.MjSpec.from_string(text.replace(_BUFFER_PLACEHOLDER, _buffer_mjcf()))
    spec.modelfiledir = str(path.parent) + "/"  # as from_file sets it, for relative asset paths
    return spec


def attach_arm_and_gripper(spec: mujoco.MjSpec, mount_site: str, assets: Path = ASSETS) -> None:
    """Attach the UR5e (``ur5e/ur5e.xml``, prefix :data:`names.ARM_PREFIX`) at the
    site ``mount_site`` of ``spec``, and the vacuum gripper
    (``vacuum_gripper/vacuum_gripper.xml``, prefix :data:`names.GRIPPER_PREFIX`) at
    the arm's flange. The one way the robot is put into a model: the cell and the
    IK's arm-only model both use it."""
    arm = mujoco.MjSpec.from_file(str(assets / "ur5e" / "ur5e.xml"))
    gripper = mujoco.MjSpec.from_file(str(assets / "vacuum_gripper" / "vacuum_gripper.xml"))
    spec.site(mount_site).attach_body(arm.body("base_link"), names.ARM_PREFIX, "")
    spec.site(names.FLANGE_SITE).attach_body(gripper.body("vacuum_gripper"), names.GRIPPER_PREFIX, "")


def compose_cell(assets: Path = ASSETS) -> mujoco.MjSpec:
    """Return the cell as one ``MjSpec`` (not yet compiled)."""
    cell = _workcell(assets)
    cell.modelname = "twin_cell"
    attach_arm_and_gripper(cell, "robot_mount", assets)
    (x0, y0, z0), (dx, dy, _dz) = PARK_HOUSING
    for k in range(POOL_SIZE):
        product = mujoco.MjSpec.from_file(str(assets / "parts" / "product.xml"))
        product.body(names.HOUSING).pos = [x0 + k * dx, y0 + k * dy, z0]
        product.body(names.CAP).pos = [x0 + k * dx, y0 + 0.1 + k * dy, 0.01]
        frame = cell.worldbody.add_frame()
        cell.attach(product, frame=frame, prefix=names.pool_prefix(k))
    return cell


def cell_xml_text(assets: Path = ASSETS) -> str:
    """The composed cell as MJCF text, as written to ``cell.xml``."""
    spec = compose_cell(assets)
    spec.compile()
    header = (
        "<!-- Generated by `twin build-cell` from the component files under assets/mjcf/;"
        " do not edit by hand. -->\n"
    )
    return header + spec.to_xml()
