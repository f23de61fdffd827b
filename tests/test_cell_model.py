"""The composed scene: loads plainly, is current, and steps cleanly."""


import mujoco
import numpy as np
import pytest

from twin.cell import names
from twin.cell.compose import ASSETS, CELL_XML, buffer_slot_positions, cell_xml_text
from twin.cell.load import check_cell_model, load_cell_model
from twin.cell.spec import load_cell
from twin.errors import TwinError

CELL = load_cell()
NAMES = names.cell_names(CELL)

from helpers import run_twin


def test_cell_xml_loads_with_plain_mujoco_and_has_every_component():
    model = mujoco.MjModel.from_xml_path(str(CELL_XML))
    for site in ("infeed_seat", "stockpile_seat", "jig_seat", "glue_start", "cure_seat", "human_work"):
        assert model.site(site).id >= 0
    assert sum(model.site(i).name.startswith("buffer_slot_") for i in range(model.nsite)) == 10
    for camera in names.CAMERAS:
        assert model.camera(camera).id >= 0
    assert model.nu == 7  # six servos + suction
    assert model.neq == CELL.pool_size == 12
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    assert len(free) == 2 * CELL.pool_size


def test_committed_cell_xml_is_what_the_components_compose_to():
    assert CELL_XML.read_text() == cell_xml_text(), "run `twin build-cell --cell glue-join --out assets/mjcf/cell.xml` and commit it"


def test_buffer_slots_are_a_2_by_5_grid_generated_from_one_definition():
    workcell = (ASSETS / "workcell" / "workcell.xml").read_text()
    assert 'name="buffer_slot' not in workcell and 'material="slot"' not in workcell, "slots are generated"
    model = mujoco.MjModel.from_xml_path(str(CELL_XML))
    b = CELL.buffer
    slots = [model.site(names.buffer_slot_site(k)) for k in range(b.slots)]
    # In slot order, one after the other, between cell 1's sites and cell 2's (workcell.xml's order).
    assert [s.id for s in slots] == list(range(slots[0].id, slots[0].id + b.slots))
    assert model.site(NAMES.site("cure")).id < slots[0].id < slots[-1].id < model.site(NAMES.site("human_work")).id
    pos = np.array([s.pos for s in slots])
    np.testing.assert_allclose(pos, buffer_slot_positions(CELL), atol=1e-12)
    np.testing.assert_allclose(pos[0], b.first_slot_m)
    grid = pos.reshape(b.slots // b.columns, b.columns, 3)
    np.testing.assert_allclose(np.diff(grid[..., 0], axis=1), b.pitch_m[0], atol=1e-9)
    np.testing.assert_allclose(np.diff(grid[..., 1], axis=0), b.pitch_m[1], atol=1e-9)
    assert grid.shape == (2, 5, 3) and np.all(pos[:, 2] == pos[0, 2])
    # Every slot lies on the tray and has its marker, a decor plate, right under it.
    tray = model.geom("buffer_tray")
    assert np.all(np.abs(pos[:, :2] - tray.pos[:2]) + np.asarray(b.marker_half_m[:2]) <= tray.size[:2])
    markers = [g for g in range(model.ngeom) if model.geom_matid[g] == model.material("slot").id]
    assert len(markers) == b.slots
    for k, g in enumerate(markers):
        np.testing.assert_allclose(model.geom_pos[g], [*pos[k, :2], b.marker_z_m], atol=1e-12)
        np.testing.assert_allclose(model.geom_size[g], b.marker_half_m)
        assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
    assert markers == list(range(tray.id + 1, tray.id + 1 + b.slots))  # right after the tray


def test_the_gripper_holds_by_contact_not_by_a_weld():
    model = load_cell_model()
    for i in range(model.neq):
        bodies = {model.body(model.eq_obj1id[i]).name, model.body(model.eq_obj2id[i]).name}
        assert not any(b.startswith(NAMES.tool_prefix) or b.startswith(NAMES.arm_prefix) for b in bodies)
    assert model.actuator(NAMES.tool_actuator).trntype == mujoco.mjtTrn.mjTRN_BODY


def test_scene_steps_10_s_of_noisy_control_without_warnings():
    model = load_cell_model()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(0)
    home = model.key_qpos[0][:6].copy()
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    steps = int(10.0 / model.opt.timestep)
    for k in range(steps):
        if k % 10 == 0:
            data.ctrl[:6] = home + rng.normal(0.0, 0.2, 6)
            data.ctrl[6] = rng.uniform(0.0, 1.0)
            data.ctrl[:] = np.clip(data.ctrl, lo, hi)
        mujoco.mj_step(model, data)
    assert all(w.number == 0 for w in data.warning), [
        (mujoco.mjtWarning(i).name, w.number) for i, w in enumerate(data.warning) if w.number
    ]
    assert np.all(np.isfinite(data.qpos))


@pytest.mark.parametrize(
    "content, expected",
    [
        (None, "not found"),
        ("<mujoco><worldbody><geom size='1'", "does not compile"),
        ("<mujoco><worldbody><geom size='1'/></worldbody></mujoco>", "has no site named"),
    ],
)
def test_bad_mjcf_gives_a_clear_error(tmp_path, content, expected):
    path = tmp_path / "cell.xml"
    if content is not None:
        path.write_text(content)
    with pytest.raises(TwinError, match=expected):
        check_cell_model(load_cell_model(path), CELL, path)


def test_cli_reports_user_mistakes_in_one_line_without_traceback(tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco>")
    for argv, expected in [
        (["cycle", "--speed", "7"], "speed factor 7 is out of range"),
        (["cycle", "--speed", "fast"], "speed factor must be a number"),
        (["cycle", "--mjcf", str(bad)], "does not compile"),
        (["cycle", "--mjcf", str(tmp_path / "missing.xml")], "not found"),
    ]:
        proc = run_twin(*argv)
        assert proc.returncode == 2
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("twin: error:") and expected in lines[0], proc.stderr
        assert "Traceback" not in proc.stderr
