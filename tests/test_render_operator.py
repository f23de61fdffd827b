"""Videos show the operator at work: it moves through its phases and the product goes
with its hand; the shared zone is coloured by the safety mode; parked products are not
drawn; stills show the operator at rest; and none of it changes the physics."""

import dataclasses

import mujoco
import numpy as np
import pytest

from twin.cell import names
from twin.cell.compose import CELL_XML
from twin.config import load_config
from twin.errors import TwinError
from twin.human.calendar import Calendar
from twin.human.motion import OperatorMotion
from twin.line.sim import Line
from twin.render.composite import render_video
from twin.render.record import record
from twin.render.hud import hud_lines
from twin.render.renderer import (
    STILL,
    VIDEO,
    ZONE_DEFAULT_RGBA,
    ZONE_GEOM,
    ZONE_RGBA,
    OffscreenRenderer,
)
from twin.robot.physics import PhysicsCell

GRIP = np.array([0.0, 0.0, 0.06])
"""The hand's centre above a held housing's centre (twin/human/motion.py)."""


@pytest.fixture(scope="module")
def clip():
    """Line time 49..56 s, a frame a second: the first product reaches its slot at ~50 s and
    the starved operator takes it at once, so the frames cover its reach and its take."""
    cfg = load_config()
    return cfg, record(cfg, "static", seconds=2.0, fps=4, speedup=4.0, seed=0, start_s=49.0)


def _frames(rec, model, data):
    """(k, t, phase or None, progress) per frame, with ``data`` composed for the last one."""
    for k in range(rec.clock.n):
        rec.apply(k, data)
        mujoco.mj_kinematics(model, data)
        t = float(rec.clock.times[k])
        phase = rec.operator.phase_at(t)
        yield k, t, phase[0] if phase else None, phase[1] if phase else None


def _housing(model, data, index):
    q = model.joint(names.pool_prefix(index) + "housing").qposadr[0]
    return data.qpos[q : q + 7].copy()


def _cap(model, data, index):
    q = model.joint(names.pool_prefix(index) + "cap").qposadr[0]
    return data.qpos[q : q + 7].copy()


def test_the_hand_reaches_into_the_slot_and_the_product_follows_it_when_taken(clip):
    cfg, rec = clip
    model = rec.backend.cell.model
    data = mujoco.MjData(model)
    cycles = rec.human_cycles()
    assert cycles, "the clip has no take"
    cycle, in_slot = cycles[0]
    assert in_slot is not None and np.allclose(in_slot[:3], cycle.slot_pos, atol=0.01)
    hand = model.geom("operator_hand_r").id
    rest = OperatorMotion(model, cfg.human.motion).targets(0.0)[2][1]
    seen = {"reach": 0, "take": 0}
    best_reach = (0.0, None)
    for k, t, phase, u in _frames(rec, model, data):
        if phase not in seen or rec.operator.cycle_at(t).t0 != cycle.t0:
            continue
        seen[phase] += 1
        housing = _housing(model, data, cycle.product)
        right = data.geom_xpos[hand]
        if phase == "reach":
            # The product waits in its slot, as the robot placed it; the hand is on its way there.
            assert np.array_equal(housing, in_slot[:7]) and np.array_equal(_cap(model, data, cycle.product),
                                                                           in_slot[7:])
            grip = cycle.slot_pos + GRIP
            assert np.linalg.norm(right - grip) < np.linalg.norm(rest - grip) + 1e-9
            if u > best_reach[0]:
                best_reach = (u, float(np.linalg.norm(right - grip)))
        else:
            # The product is in the hand: its housing where the motion holds it, under the drawn hand
            # (within the arm's IK, as tests/test_operator_motion.py), the cap seated on it, out of its slot.
            assert np.allclose(housing[:3], rec.operator.targets(t)[4], atol=1e-12)
            assert np.linalg.norm(housing[:3] + GRIP - right) < 0.01
            cap = _cap(model, data, cycle.product)
            assert cap[2] > housing[2] and np.linalg.norm(cap[:2] - housing[:2]) < 1e-6
            assert np.linalg.norm(housing[:3] - cycle.slot_pos) > 0.01
    assert seen["reach"] >= 2 and seen["take"] >= 2, seen
    u, gap = best_reach
    assert u > 0.8 and gap < 0.03  # late in the reach the hand is on the product in its slot
    # The recorded physics still has the product at the station from the take on (only the frames move it).
    k = next(k for k in range(rec.clock.n) if rec.clock.times[k] > cycle.t0)
    q = model.joint(names.pool_prefix(cycle.product) + "housing").qposadr[0]
    assert np.allclose(rec.clock.states[k][q : q + 2], rec.backend.cell.human_qpos()[:2], atol=1e-3)


def test_parked_products_are_not_drawn_and_the_physics_model_is_left_alone(clip):
    _, rec = clip
    model = rec.backend.cell.model
    before = model.geom_rgba.copy()
    data = mujoco.MjData(model)
    renderer = OffscreenRenderer(model, 64, 48, VIDEO)
    try:
        rec.apply(0, data)
        mujoco.mj_kinematics(model, data)
        mujoco.mj_camlight(model, data)
        renderer.render(data, "overview")
        parked = renderer.hidden
        in_use = [i for i in range(12) if i not in parked]
        assert parked and in_use
        drawn = {renderer.scene.geoms[i].objid for i in range(renderer.scene.ngeom)
                 if renderer.scene.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM}
        for index in range(12):
            geoms = [model.geom(names.pool_prefix(index) + part).id for part in ("housing", "cap")]
            at_park = np.allclose(_housing(model, data, index)[:3], rec.backend.cell.parked_qpos(index)[:3],
                                  atol=0.01)
            assert (index in parked) == at_park
            if index in parked:
                assert all(renderer.model.geom_rgba[g, 3] == 0.0 and g not in drawn for g in geoms)
            else:
                assert all(renderer.model.geom_rgba[g, 3] == 1.0 for g in geoms)
    finally:
        renderer.close()
    assert np.array_equal(model.geom_rgba, before)


def test_the_shared_zone_takes_the_colour_of_the_safety_mode_and_the_hud_names_it(clip):
    cfg, rec = clip
    model = rec.backend.cell.model
    zone = model.geom(ZONE_GEOM).id
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    colours = {}
    for mode in (None, *ZONE_RGBA):
        renderer = OffscreenRenderer(model, 32, 32, VIDEO, safety_mode=mode)
        try:
            renderer.render(data, "overview")
            scene = renderer.scene
            drawn = [scene.geoms[i].rgba.copy() for i in range(scene.ngeom)
                     if scene.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM and scene.geoms[i].objid == zone]
            assert len(drawn) == 1
            colours[mode] = tuple(np.round(drawn[0], 4))
            assert np.allclose(drawn[0], ZONE_DEFAULT_RGBA if mode is None else ZONE_RGBA[mode], atol=1e-6)
            renderer.set_safety_mode("ssm")
            renderer.render(data, "overview")
            assert np.allclose(renderer.model.geom_rgba[zone], ZONE_RGBA["ssm"])
        finally:
            renderer.close()
    assert len(set(colours.values())) == 4  # green (no mode), grey, amber, blue
    assert np.allclose(model.geom_rgba[zone], ZONE_DEFAULT_RGBA)  # the physics' model keeps its own
    with pytest.raises(TwinError, match="safety mode 'fast'"):
        OffscreenRenderer(model, 32, 32, VIDEO, safety_mode="fast")
    assert rec.safety_mode == cfg.safety.mode == "ssm"  # the default
    assert "safety: ssm" in hud_lines(rec.hud(0, 0, Calendar(cfg.line)))
    off = dataclasses.replace(rec, cfg=load_config(overrides={"safety": {"mode": "off"}}))
    assert off.safety_mode == "off" and "safety: off" in hud_lines(off.hud(0, 0, Calendar(cfg.line)))


def test_a_still_shows_the_operator_at_rest_without_changing_the_cell():
    cell = PhysicsCell()
    model, data = cell.model, cell.data
    mujoco.mj_forward(model, data)
    mocap = data.mocap_pos.copy(), data.mocap_quat.copy()
    renderer = OffscreenRenderer(model, 32, 32, STILL)
    try:
        renderer.render(data, "overview")
        scene = renderer.scene
        hand = model.geom("operator_hand_r").id
        drawn = [scene.geoms[i].pos.copy() for i in range(scene.ngeom)
                 if scene.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM and scene.geoms[i].objid == hand]
        posed = mujoco.MjData(model)
        OperatorMotion(model, load_config().human.motion).apply(posed, 0.0)  # no cycle: at rest
        mujoco.mj_kinematics(model, posed)
        assert len(drawn) == 1 and np.linalg.norm(drawn[0] - posed.geom_xpos[hand]) < 1e-5
        assert np.linalg.norm(drawn[0] - data.geom_xpos[hand]) > 0.1  # not the arms-up build pose
        assert renderer.hidden == tuple(range(12))  # a fresh cell: every product parked
    finally:
        renderer.close()
    assert np.array_equal(data.mocap_pos, mocap[0]) and np.array_equal(data.mocap_quat, mocap[1])


def test_rendering_leaves_the_physics_trace_as_it_is(clip, tmp_path):
    cfg, rec = clip
    states = [s.copy() for s in rec.clock.states]
    mocap = rec.backend.cell.data.mocap_pos.copy()
    stats = render_video([rec], tmp_path / "operator.mp4", 64, 48, 4, "overview", progress=False)
    assert stats["frames"] == rec.clock.n
    assert all(np.array_equal(a, b) for a, b in zip(states, rec.clock.states))
    assert np.array_equal(rec.backend.cell.data.mocap_pos, mocap)
    from twin.control.registry import make_controller
    from twin.robot.backends import PhysicsBackend, cycle_table

    table = cycle_table(cfg)
    plain = Line(cfg, PhysicsBackend(cfg, table=table), np.random.default_rng(0), days=rec.line.days)
    controller = make_controller("static", cfg, table)
    while plain.t_robot < rec.line.t_robot and not plain.done:
        plain.step(controller(plain.observe()))
    assert plain.trace and plain.trace == rec.line.trace


def test_with_safety_on_the_frames_pose_the_operator_the_physics_moved():
    """With a safety mode the physics moves the operator itself (fed through the recording
    backend's ``human_feed``); the frames' cycles are the same ones."""
    cfg = load_config(overrides={"safety": {"mode": "ssm"}})
    rec = record(cfg, "static", seconds=1.0, fps=2, speedup=4.0, seed=0, start_s=49.0)
    physics = rec.backend.cell.operator
    assert physics is not None and rec.backend.human_feed is not None
    ours = [c for c, _ in rec.human_cycles()]
    theirs = [physics.cycle_at(c.t0 + 1e-6) for c in ours]
    assert ours and all(b is not None for b in theirs)
    assert [(c.t0, c.ct, c.product) for c in ours] == [(c.t0, c.ct, c.product) for c in theirs]
    assert all(np.array_equal(a.slot_pos, b.slot_pos) for a, b in zip(ours, theirs))
    assert rec.safety_mode == "ssm"


def test_a_stills_shadow_map_covers_the_whole_floor():
    """The speckle ('moiré') on the far floor of renders/cell.png came from shadow-map lookups
    beyond the map's edge; a still's map now reaches every corner of the floor."""
    m = mujoco.MjModel.from_xml_path(str(CELL_XML))
    floor = m.geom("floor").id
    half = m.geom_size[floor][:2]
    corners = np.array([[sx * half[0], sy * half[1], 0.0] for sx in (-1, 1) for sy in (-1, 1)]) + m.geom_pos[floor]
    reach = float(np.max(np.linalg.norm(corners - m.stat.center, axis=1)))
    assert STILL.shadow_clip * m.stat.extent > reach > m.vis.map.shadowclip * m.stat.extent
    assert STILL.shadow_size >= 4096
