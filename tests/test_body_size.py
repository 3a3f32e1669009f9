"""A robot's size (wbc.body_size) against independent computations, and the scaling to it.

Independent: MuJoCo's own kinematics of the same URDF (joint anchors, the robot's subtree CoM
and mass), the sum of pinocchio's link inertias, and link lengths measured by forward
kinematics at seeded random configurations (they do not change with the posture).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.body_size import SCALES, TALOS, BodySize, body_size
from wbc.errors import ConfigError, UnknownNameError
from wbc.motion.ik import SIDES, arm_joints, chain_joints
from wbc.sim import Simulator


@pytest.fixture(scope="module")
def measured(robot):
    return body_size(robot), Simulator(robot)


def _anchor(sim, joint: str) -> np.ndarray:
    j = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    assert j >= 0, joint
    return sim.data.xanchor[j].copy()


def test_mass_and_weight_against_the_link_inertias_and_mujoco(robot, measured):
    size, sim = measured
    links = sum(I.mass for I in robot.model.inertias)
    assert size.mass == pytest.approx(links, rel=1e-12)
    root = sim.model.jnt_bodyid[0]  # the free joint's body: the robot's root
    assert size.mass == pytest.approx(float(sim.model.body_subtreemass[root]), rel=1e-9)
    assert size.weight == pytest.approx(size.mass * 9.81, rel=1e-12)


def test_com_height_against_mujoco_and_a_hand_built_posture(robot, measured):
    size, sim = measured
    root = sim.model.jnt_bodyid[0]
    soles = [sim.frame_placement(robot.foot(s))[1] for s in SIDES]
    ground = 0.5 * (soles[0][2] + soles[1][2])
    assert size.com_height == pytest.approx(float(sim.data.subtree_com[root][2]) - ground, abs=1e-6)
    # a hand-built posture: the nominal one with the knees bent 0.3 rad more; the CoM by the
    # mass-weighted link centres (oMi · lever), not pinocchio's centerOfMass
    q = robot.q_nominal.copy()
    nb = robot.nq - robot.na
    for s in SIDES:
        knee = chain_joints(robot, robot.foot(s))[3]
        q[nb + knee] += 0.3
    prof = dataclasses.replace(robot.profile, extra_frames=())
    bent = wbc.RobotModel(robot.model.copy(), prof, q_nominal=q)
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    z = sum(I.mass * (d.oMi[i].act(I.lever))[2] for i, I in enumerate(robot.model.inertias))
    z /= sum(I.mass for I in robot.model.inertias)
    z_sole = np.mean([d.oMf[robot.frame_id(robot.foot(s))].translation[2] for s in SIDES])
    assert body_size(bent).com_height == pytest.approx(z - z_sole, abs=1e-12)
    assert body_size(bent).pendulum_time == pytest.approx(math.sqrt((z - z_sole) / 9.81), rel=1e-12)


def test_leg_length_and_shoulder_height_against_mujoco_joint_anchors(robot, measured):
    size, sim = measured
    names = robot.joint_names
    legs, shoulders = [], []
    soles = {s: sim.frame_placement(robot.foot(s))[1] for s in SIDES}
    ground = 0.5 * (soles["left"][2] + soles["right"][2])
    for s in SIDES:
        legs.append(np.linalg.norm(_anchor(sim, names[chain_joints(robot, robot.foot(s))[0]]) - soles[s]))
        shoulders.append(_anchor(sim, names[arm_joints(robot, s)[0]])[2] - ground)
    assert size.leg_length == pytest.approx(float(np.mean(legs)), abs=1e-6)
    assert size.shoulder_height == pytest.approx(float(np.mean(shoulders)), abs=1e-6)
    assert (size.foot_length, size.foot_width) == robot.sole_size


def test_arm_reach_is_the_chain_length_at_any_posture(robot, measured, random_q):
    """The reach is the sum of the arm's link lengths: measured between joint origins placed by
    forward kinematics at seeded random configurations it is the same, and no posture puts the
    hand farther than it from the shoulder (equality only with every link aligned)."""
    size, _ = measured
    m, d = robot.model, robot.model.createData()
    first = m.njoints - len(robot.joint_names)
    for seed in range(3):
        q = random_q(robot, seed)
        pin.framesForwardKinematics(m, d, q)
        for s in SIDES:
            arm = [j + first for j in arm_joints(robot, s)]
            pts = [d.oMi[j].translation for j in arm] + [d.oMf[robot.frame_id(robot.hand(s))].translation]
            length = sum(np.linalg.norm(b - a) for a, b in zip(pts[:-1], pts[1:], strict=True))
            assert length == pytest.approx(size.arm_reach, abs=1e-9)
            assert np.linalg.norm(pts[-1] - pts[0]) <= size.arm_reach + 1e-12


def test_talos_reference_is_talos_size(talos):
    got = body_size(talos)
    for f in dataclasses.fields(BodySize):
        assert getattr(got, f.name) == pytest.approx(getattr(TALOS, f.name), rel=1e-12), f.name


def test_scaling_reproduces_talos_and_scales_g1(talos):
    st = body_size(talos)
    for kind in SCALES:
        assert st.factor(kind) == pytest.approx(1.0, abs=1e-12)
    assert st.scale(0.16, "length") == pytest.approx(0.16, abs=1e-12)
    assert st.scale((0.35, 0.6), "time") == pytest.approx((0.35, 0.6), abs=1e-12)
    g1 = body_size(wbc.load_robot("g1"))
    assert g1.scale(0.16, "length") == pytest.approx(0.16 * g1.com_height / st.com_height, rel=1e-12)
    assert g1.scale(1000.0, "force") == pytest.approx(1000.0 * g1.mass / st.mass, rel=1e-12)
    assert g1.scale(0.6, "time") == pytest.approx(0.6 * math.sqrt(g1.com_height / st.com_height), rel=1e-12)
    assert g1.scale(0.5, "speed") == pytest.approx(0.5 * math.sqrt(g1.com_height / st.com_height), rel=1e-12)
    with pytest.raises(UnknownNameError, match="length"):
        g1.factor("lenght")
    armless = dataclasses.replace(g1, arm_reach=None, shoulder_height=None)
    with pytest.raises(ConfigError, match="no hands"):
        armless.scale(0.78, "reach")
