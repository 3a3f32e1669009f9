"""wbc.motion.ik on its own: every posture checked with pinocchio's forward kinematics on a fresh data.

* Limb chains come from the kinematic tree: on Talos they are the ``leg_*`` and ``arm_<side>_*``
  joints, on the G1 its hip/knee/ankle and shoulder/elbow/wrist joints.
* reach_ik puts the frame on the point with its z axis along the given axis, moving only the
  named joints, within their limits.
* squat_posture lowers the CoM by the asked drop with the soles on their nominal placements.
* stance_ik meets soles, CoM and base rotation; multi_contact_posture its level-1 targets.
* add_frame places a frame where its parent's placement says.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.errors import ConfigError, UnknownNameError
from wbc.motion.ik import (
    add_frame,
    arm_joints,
    chain_joints,
    leg_joints,
    multi_contact_posture,
    reach_ik,
    squat_posture,
    stance_ik,
)
from wbc.robot import load_robot


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def _fk(robot, q):
    d = robot.model.createData()
    pin.framesForwardKinematics(robot.model, d, q)
    return d


def test_limb_chains_from_the_tree(talos):
    names = talos.joint_names
    assert [names[i] for i in leg_joints(talos)] == [n for n in names if n.startswith("leg_")]
    for side in ("left", "right"):
        assert [names[i] for i in arm_joints(talos, side)] == [f"arm_{side}_{k}_joint" for k in range(1, 8)]
        # the whole chain of a hand also holds the torso joints
        whole = {names[i] for i in chain_joints(talos, talos.hand(side))}
        assert {"torso_1_joint", "torso_2_joint"} <= whole
    g1 = load_robot("g1")
    legs = [g1.joint_names[i] for i in leg_joints(g1)]
    assert len(legs) == 12 and all(any(k in n for k in ("hip", "knee", "ankle")) for n in legs)
    arm = [g1.joint_names[i] for i in arm_joints(g1, "left")]
    assert arm and all(n.startswith("left_") and any(k in n for k in ("shoulder", "elbow", "wrist")) for n in arm)


def test_bad_limb_names(talos):
    with pytest.raises(UnknownNameError, match="left_sole_link"):
        chain_joints(talos, "left_sole_lnk")
    with pytest.raises(ConfigError, match="left"):
        arm_joints(talos, "middle")


def test_reach_puts_the_frame_on_the_point(talos):
    r = talos
    frame = "gripper_right_fingertips"
    arm = [r.joint_names[i] for i in arm_joints(r, "right", frame)]
    p = np.array([0.45, -0.25, 1.05])
    axis = np.array([-1.0, 0.0, 0.0])
    q, R = reach_ik(r, r.q_nominal, frame, p, axis, arm)
    M = _fk(r, q).oMf[r.frame_id(frame)]
    np.testing.assert_allclose(M.translation, p, atol=1e-6)
    assert M.rotation[:, 2] @ axis > 1 - 1e-9
    np.testing.assert_allclose(R, M.rotation, atol=1e-12)
    # only the arm moved, inside its limits
    m = r.model
    iq = [m.joints[m.getJointId(j)].idx_q for j in arm]
    others = np.setdiff1d(np.arange(r.nq), iq)
    np.testing.assert_array_equal(q[others], r.q_nominal[others])
    assert np.all(q[iq] >= m.lowerPositionLimit[iq]) and np.all(q[iq] <= m.upperPositionLimit[iq])


def test_squat_lowers_the_com_with_the_soles_in_place(talos):
    r = talos
    q = squat_posture(r, 0.08)
    d0, d = _fk(r, r.q_nominal), _fk(r, q)
    c0 = pin.centerOfMass(r.model, r.model.createData(), r.q_nominal)
    c = pin.centerOfMass(r.model, r.model.createData(), q)
    assert c0[2] - c[2] == pytest.approx(0.08, abs=1e-6)
    for s in ("left", "right"):
        f = r.frame_id(r.foot(s))
        assert np.linalg.norm(pin.log6(d0.oMf[f].actInv(d.oMf[f])).vector) < 1e-8
    np.testing.assert_allclose(q[3:7], r.q_nominal[3:7], atol=1e-12)  # the base keeps its orientation


def test_stance_meets_soles_com_and_base_rotation(talos):
    r = talos
    m = r.model
    d = m.createData()
    feet = [r.frame_id(r.foot(s)) for s in ("left", "right")]
    d0 = _fk(r, r.q_nominal)
    targets = [pin.SE3(d0.oMf[f]) for f in feet]
    c0 = pin.centerOfMass(m, m.createData(), r.q_nominal)
    com = c0 + np.array([0.01, 0.0, -0.05])
    R = pin.rpy.rpyToMatrix(0.0, 0.1, 0.0)
    cols = np.r_[np.arange(6), r.n_base + np.array(leg_joints(r))]
    q = stance_ik(m, d, r.q_nominal, cols, feet, targets, com, R)
    dq = _fk(r, q)
    for f, T in zip(feet, targets, strict=True):
        assert np.linalg.norm(pin.log6(dq.oMf[f].actInv(T)).vector) < 1e-9
    np.testing.assert_allclose(pin.centerOfMass(m, m.createData(), q), com, atol=1e-9)
    np.testing.assert_allclose(pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix(), R, atol=1e-9)
    moved = np.flatnonzero(pin.difference(m, r.q_nominal, q))
    assert set(moved) <= set(cols)


def test_multi_contact_posture_meets_level_one(talos):
    r = talos
    # reachable targets: those of a posture with the knees bent and the left arm forward
    q_goal = squat_posture(r, 0.05)
    for j, a in ((1, -0.6), (2, 0.3), (4, -1.0)):
        q_goal[7 + r.joint_names.index(f"arm_left_{j}_joint")] = a
    dg = _fk(r, q_goal)
    hard = [(r.foot(s), pin.SE3(dg.oMf[r.frame_id(r.foot(s))]), True) for s in ("left", "right")]
    hard.append((r.hand("left"), pin.SE3(dg.oMf[r.frame_id(r.hand("left"))]), False))
    com = pin.centerOfMass(r.model, r.model.createData(), q_goal)
    q, residual = multi_contact_posture(r, hard, com, [], r.q_nominal)
    assert residual < 1e-6
    d = _fk(r, q)
    for frame, M, full in hard:
        X = d.oMf[r.frame_id(frame)]
        np.testing.assert_allclose(X.translation, M.translation, atol=1e-6)
        if full:
            assert np.linalg.norm(pin.log3(X.rotation.T @ M.rotation)) < 1e-6
    np.testing.assert_allclose(pin.centerOfMass(r.model, r.model.createData(), q), com, atol=1e-6)
    assert np.all(q[7:] >= r.model.lowerPositionLimit[7:]) and np.all(q[7:] <= r.model.upperPositionLimit[7:])
    assert np.linalg.norm(q[3:7]) == pytest.approx(1.0, abs=1e-12)


def test_add_frame_places_it_on_its_parent():
    r = load_robot("talos")
    R = pin.rpy.rpyToMatrix(0.1, 0.2, 0.3)
    assert add_frame(r, "test_tip", "arm_left_7_link", (0.01, 0.02, 0.03), R) == "test_tip"
    n = len(r.model.frames)
    add_frame(r, "test_tip", "arm_left_7_link", (9.0, 9.0, 9.0))  # already there: unchanged
    assert len(r.model.frames) == n
    d = _fk(r, r.q_nominal)
    P = d.oMf[r.frame_id("arm_left_7_link")]
    X = d.oMf[r.frame_id("test_tip")]
    np.testing.assert_allclose(X.translation, P.translation + P.rotation @ np.array([0.01, 0.02, 0.03]), atol=1e-12)
    np.testing.assert_allclose(X.rotation, P.rotation @ R, atol=1e-12)
    r.update(r.q_nominal, np.zeros(r.nv))  # the robot's data was renewed with the frame
    np.testing.assert_allclose(r.placement("test_tip").translation, X.translation, atol=1e-12)
