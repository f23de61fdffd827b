"""The operator's body moves through the phases of each human cycle (twin/human/motion.py)."""

import mujoco
import numpy as np
import pytest

from twin.cell import names
from twin.cell.compose import CELL_XML
from twin.config import load_config
from twin.errors import TwinError
from twin.human.motion import FOREARM_M, HAND_M, UPPER_ARM_M, HumanCycle, OperatorMotion


@pytest.fixture(scope="module")
def scene():
    m = mujoco.MjModel.from_xml_path(str(CELL_XML))
    return m, mujoco.MjData(m), OperatorMotion(m, load_config().human.motion)


def _hand(m, d, side):
    return d.geom_xpos[m.geom(f"operator_hand_{side}").id].copy()


def test_a_cycle_reaches_into_the_slot_works_at_the_station_and_puts_on_the_outfeed(scene):
    m, d, op = scene
    op.clear()
    slot = m.site(names.buffer_slot_site(3)).pos.copy()
    op.schedule(HumanCycle(100.0, 50.0, slot, product=4))
    shares = load_config().human.motion
    t_grip = 100.0 + 50.0 * shares.reach_share
    t_work = 100.0 + 50.0 * (shares.reach_share + shares.take_share + shares.work_share / 2)
    t_put = 100.0 + 50.0 * (1.0 - shares.return_share)
    hands = {}
    for t in (99.0, t_grip, t_work, t_put, 151.0):
        held = op.apply(d, t)
        mujoco.mj_kinematics(m, d)
        hands[t] = (_hand(m, d, "r"), held)
    rest, _ = hands[99.0]
    assert hands[99.0][1] == (None, None) and hands[151.0][1] == (None, None)
    # The right hand is on the product in its slot at the grip, at the station mid-work, over the outfeed at the put.
    assert np.linalg.norm(hands[t_grip][0] - (slot + [0, 0, 0.06])) < 0.01
    assert np.linalg.norm(hands[t_work][0][:2] - m.site("human_work").pos[:2]) < 0.1
    product, held = hands[t_put][1]
    assert product == 4 and np.linalg.norm(held - m.site("outfeed").pos) < 0.01
    assert np.linalg.norm(hands[151.0][0] - rest) < 1e-9


def test_the_arms_keep_their_lengths_and_a_tired_operator_moves_slower(scene):
    m, d, op = scene
    op.clear()
    slot = m.site(names.buffer_slot_site(0)).pos.copy()
    op.schedule(HumanCycle(0.0, 40.0, slot, 0))
    op.schedule(HumanCycle(40.0, 60.0, slot, 1))
    for t in np.linspace(0.0, 100.0, 401):
        op.apply(d, t)
        mujoco.mj_kinematics(m, d)
        for side in "lr":
            upper = d.xpos[m.body(f"operator_upper_arm_{side}").id]
            fore = d.xpos[m.body(f"operator_forearm_{side}").id]
            hand = _hand(m, d, side)
            assert np.linalg.norm(fore - upper) == pytest.approx(UPPER_ARM_M, abs=1e-6)
            assert np.linalg.norm(hand - fore) == pytest.approx(FOREARM_M + HAND_M, abs=1e-6)
    # The reach of the 60 s cycle lasts 1.5 times that of the 40 s one.
    assert op.phase_at(40.0 * 0.08 - 1e-6)[0] == "reach" and op.phase_at(40.0 * 0.08 + 1e-6)[0] == "take"
    assert op.phase_at(40.0 + 60.0 * 0.08 - 1e-6)[0] == "reach" and op.phase_at(40.0 + 60.0 * 0.08 + 1e-6)[0] == "take"


def test_the_shares_must_add_up_to_one():
    with pytest.raises(TwinError, match="human.motion shares must add up to 1"):
        load_config(overrides={"human": {"motion": {"work_share": 0.5}}})


def test_the_hand_reaches_every_buffer_slot_and_the_outfeed(scene):
    m, d, op = scene
    shares = load_config().human.motion
    for k in range(10):
        op.clear()
        slot = m.site(names.buffer_slot_site(k)).pos.copy()
        op.schedule(HumanCycle(0.0, 50.0, slot, k))
        op.apply(d, 50.0 * shares.reach_share)
        mujoco.mj_kinematics(m, d)
        assert np.linalg.norm(_hand(m, d, "r") - (slot + [0, 0, 0.06])) < 0.01, k
    op.apply(d, 50.0 * (1.0 - shares.return_share))
    mujoco.mj_kinematics(m, d)
    assert np.linalg.norm(_hand(m, d, "r") - (m.site("outfeed").pos + [0, 0, 0.06])) < 0.01


def test_giving_way_retraces_the_reach_waits_at_rest_and_ends_the_cycle_later_by_as_much(scene):
    m, d, op = scene
    op.clear()
    slot = m.site(names.buffer_slot_site(2)).pos.copy()
    op.schedule(HumanCycle(10.0, 50.0, slot, 5))  # reach: 4 s (share 0.08)

    def hand(t):
        op.apply(d, t)
        mujoco.mj_kinematics(m, d)
        return _hand(m, d, "r")

    rest, at_1s, at_3s = hand(9.0), hand(11.0), hand(13.0)
    op.withdraw(13.0)  # 3 s into the reach
    assert op.giving_way(14.0) and op.phase_at(15.0)[0] == "reach"
    # Backwards along the same path: 2 s after the withdrawal the hand is where it was 1 s into the reach.
    assert np.linalg.norm(hand(15.0) - at_1s) < 1e-9
    assert np.linalg.norm(hand(16.0) - rest) < 1e-9 and np.linalg.norm(hand(20.0) - rest) < 1e-9  # waits at rest
    assert op.wait_s(20.0) == (10.0, pytest.approx(10.0))  # 3 s out, 3 s back, 4 s waiting
    assert op.cycle_at(1000.0) is not None  # while it waits, the cycle's end is open
    op.resume(20.0)
    assert not op.giving_way(20.5)
    assert np.linalg.norm(hand(23.0) - at_3s) < 1e-9  # the reach begun again from rest
    assert op.lost_s(0, 30.0) == pytest.approx(10.0) and op.lost_s(0, 100.0) == pytest.approx(10.0)
    assert op.cycle_at(69.9) is not None and op.cycle_at(70.1) is None  # 50 s of motion + 10 s given way
    assert np.linalg.norm(hand(70.1) - rest) < 1e-9
    with pytest.raises(ValueError, match="no operator cycle runs"):
        op.withdraw(80.0)


def test_the_tabled_poses_of_a_move_stay_within_microns_of_the_inverse_kinematics(scene):
    """In a reach, take, put or return the pose is read from a table of the move and is
    linear between its samples; every segment's axis ends and the held product must stay
    within POSE_TABLE_ERROR_M of where the inverse kinematics put them, for every slot."""
    from twin.human.motion import POSE_TABLE_ERROR_M, PHASES

    m, d, op = scene
    exact = mujoco.MjData(m)
    op.clear()
    for k in range(10):
        op.schedule(HumanCycle(10.0 + 50.0 * k, 45.0, m.site(names.buffer_slot_site(k)).pos.copy(), k))
    segments = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name.startswith("operator_")]
    half = np.array([m.geom_size[g][1] if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE else 0.0 for g in segments])
    worst, phases = 0.0, set()
    for t in np.random.default_rng(0).uniform(0.0, 10.0 + 50.0 * 10, 4000):
        product, held = op.apply(d, t)
        body, bend, left, right, product_ik, held_ik = op._pose(t)
        positions, quats = op._segments(body, bend, left, right)
        exact.mocap_pos[op._mocap_rows], exact.mocap_quat[op._quat_rows] = positions, quats
        mujoco.mj_kinematics(m, d)
        mujoco.mj_kinematics(m, exact)
        ends = []
        for data in (d, exact):
            axis = data.geom_xmat[segments].reshape(-1, 3, 3)[:, :, 2] * half[:, None]
            ends.append(np.concatenate([data.geom_xpos[segments] - axis, data.geom_xpos[segments] + axis]))
        worst = max(worst, float(np.linalg.norm(ends[0] - ends[1], axis=1).max()))
        assert product == product_ik and (held is None) == (held_ik is None)
        if held is not None:
            assert np.linalg.norm(held - held_ik) < POSE_TABLE_ERROR_M
        if (phase := op.phase_at(t)) is not None:
            phases.add(phase[0])
    assert phases == set(PHASES)
    assert worst < POSE_TABLE_ERROR_M, worst
