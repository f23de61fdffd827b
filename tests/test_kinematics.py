"""The MJCF arm against UR's DH table."""

import mujoco
import numpy as np

from twin.cell import catalogue, names
from twin.cell.dh import dh_forward
from twin.cell.load import load_cell_model
from twin.cell.spec import load_cell

UR5E = catalogue.robot("ur5e")
ARM_XML = UR5E.mjcf_path
NAMES = names.cell_names(load_cell())
ARM_JOINTS = [j.removeprefix(UR5E.prefix) for j in UR5E.joints]
"""Joint names in ur5e.xml itself, base to flange."""
ARM_SERVOS = list(UR5E.axes)
UR5E_MASSES, UR5E_COM = np.array(UR5E.dh.masses_kg), np.array(UR5E.dh.com_m)


def _frame(data, site):
    return data.site(site).xpos.copy(), data.site(site).xmat.reshape(3, 3).copy()


def test_flange_matches_dh_anywhere_in_the_joint_range():
    model = mujoco.MjModel.from_xml_path(str(ARM_XML))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    lo, hi = model.jnt_range[:, 0], model.jnt_range[:, 1]
    for _ in range(500):
        q = rng.uniform(lo, hi)
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        base_p, base_r = _frame(data, "base")
        flange_p, flange_r = _frame(data, "flange")
        expected = dh_forward(q, UR5E.dh)
        p = base_r.T @ (flange_p - base_p)
        r = base_r.T @ flange_r
        assert np.linalg.norm(p - expected[:3, 3]) < 1e-3
        angle = np.arccos(np.clip((np.trace(r.T @ expected[:3, :3]) - 1) / 2, -1, 1))
        assert np.degrees(angle) < 0.5


def test_flange_matches_dh_in_the_composed_cell():
    model = load_cell_model()
    data = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    qadr = [model.joint(j).qposadr[0] for j in NAMES.arm_joints]
    for _ in range(100):
        q = rng.uniform(-np.pi, np.pi, 6)
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        base_p, base_r = _frame(data, NAMES.base_site)
        flange_p, _ = _frame(data, NAMES.flange_site)
        assert np.linalg.norm(base_r.T @ (flange_p - base_p) - dh_forward(q, UR5E.dh)[:3, 3]) < 1e-3


def test_link_masses_and_centres_of_mass_follow_the_dh_table():
    model = mujoco.MjModel.from_xml_path(str(ARM_XML))
    data = mujoco.MjData(model)
    q = np.array([0.3, -1.1, 0.7, -0.4, 1.2, 0.5])
    data.qpos[:] = q
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    links = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link", "wrist_3_link"]
    base_p, base_r = _frame(data, "base")
    for i, link in enumerate(links):
        body = model.body(link)
        assert np.isclose(body.mass[0], UR5E_MASSES[i])
        frame_i = dh_forward(q, UR5E.dh, upto=i + 1)
        expected = frame_i[:3, :3] @ UR5E_COM[i] + frame_i[:3, 3]
        com = base_r.T @ (data.xipos[body.id] - base_p)
        assert np.linalg.norm(com - expected) < 1e-6


def test_joint_ranges_and_speed_limit_are_the_ur5e_datasheet_values():
    from twin.motion.params import MotionParams

    model = mujoco.MjModel.from_xml_path(str(ARM_XML))
    for joint in ("shoulder_pan_joint", "shoulder_lift_joint", "wrist_1_joint", "wrist_2_joint",
                  "wrist_3_joint"):
        assert np.allclose(model.joint(joint).range, [-2 * np.pi, 2 * np.pi], atol=1e-5)
    assert np.allclose(model.joint("elbow_joint").range, [-np.pi, np.pi], atol=1e-5)
    for servo, joint in zip(ARM_SERVOS, ARM_JOINTS):  # a servo's range is its joint's
        assert np.allclose(model.actuator(servo).ctrlrange, model.joint(joint).range)
    assert np.allclose(MotionParams().v_max, np.radians(180.0)) and len(MotionParams().v_max) == 6


def test_servo_force_limits_are_the_ur5e_joint_torques():
    model = mujoco.MjModel.from_xml_path(str(ARM_XML))
    for servo, torque in zip(ARM_SERVOS, [150, 150, 150, 28, 28, 28]):  # size-3, size-1 joints
        assert np.allclose(model.actuator(servo).forcerange, [-torque, torque])


def test_joints_and_servos_are_named_as_in_menagerie_and_as_names_py_says():
    assert ARM_JOINTS == [f"{s}_joint" for s in ARM_SERVOS]
    assert len(set(ARM_JOINTS) | set(ARM_SERVOS)) == 12  # no joint shares its servo's name
    arm, cell = mujoco.MjModel.from_xml_path(str(ARM_XML)), load_cell_model()
    for model, prefix in ((arm, ""), (cell, UR5E.prefix)):
        for k, (joint, servo) in enumerate(zip(ARM_JOINTS, ARM_SERVOS)):
            assert model.actuator(prefix + servo).trnid[0] == model.joint(prefix + joint).id
            assert model.actuator(prefix + servo).id == k  # base to flange, first in the model
