"""The wipe_window behaviour (tasks/wipe_window.py, the paper's V.E) and the pieces it adds.

* The plan meets the issue: a wall with a window, >= 1 step of approach, a hand contact on
  the window (normal into the robot), 20 N, >= 0.3 m of wiping path, two side steps along the
  wall with the contact kept, the wiping pose reachable (IK).
* A moving contact reference (``Contact.set_reference``) turns the contact constraint into
  Jc q̈ + J̇c v = a_ref − kp e − kd (ė − v_ref); ``anchor`` returns to a fixed contact.
* ``internal_force_choice = False`` takes a contact out of the section V.A rows.
* The runner logs the hand at the behaviour's frame (``log_hand_frames``) in the first
  second, with both controllers, before the hand reaches the wall. The full run (17 s simulated) is a benchmark.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from wbc.behaviour import load_behaviour
from wbc.contacts import PlaneContact, PointContact
from wbc.errors import ConfigError
from wbc.internal_forces import internal_force_rows
from wbc.robot import load_robot
from wbc.sim.props import Wall

CONTROLLERS = ("analytic", "qp")


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


@pytest.fixture(scope="module")
def behaviour(talos):
    return load_behaviour("wipe_window")(talos)


def test_plan_meets_the_issue(behaviour, talos):
    b = behaviour
    cls = type(b)
    assert cls.default_robot == "talos"
    (wall,) = b.props()
    assert isinstance(wall, Wall) and wall.x == b.wall_x
    assert wall.window_friction <= 0.3  # low: the hand slides
    # the wiping path and the side slide lie inside the window
    y0, y1, z0, z1 = wall.window_bounds()
    ys = b.p_center[1] + np.array(b.wipe_offsets)
    assert y0 < ys.min() - 0.05 and ys.max() + b.n_side * b.side_step + 0.05 < y1
    assert z0 + 0.05 < b.hand_z < z1 - 0.05
    # walk to the wall first: >= 1 forward step, all done before the hand moves
    fwd = b.plan_a.steps
    assert len(fwd) >= 2 and b.n_steps * b.step_length >= 0.15
    assert fwd[-1].t_end <= b.t_raise
    # 20 N, >= 0.3 m of wiping path
    assert b.normal_force == 20.0
    assert float(np.sum(np.abs(np.diff(b.wipe_offsets)))) >= 0.3
    tl = b.tl
    assert b.t_make_latest + b.force_delay + b.force_ramp <= tl["wipe"] < tl["wipe_end"] < tl["side"]
    # two side steps along the wall (+y), after the wiping; the hand slides along
    side = b.plan_b.steps
    assert len(side) == 2 * b.n_side >= 4
    assert all(st.t_start >= tl["side"] for st in side) and side[-1].t_end <= tl["side_end"] <= cls.duration
    dy = {s: [st.position[1] for st in side if st.side == s] for s in ("left", "right")}
    assert dy["left"][-1] - b.plan_a.final_left[1] == pytest.approx(b.n_side * b.side_step)
    assert dy["right"][-1] - b.plan_a.final_right[1] == pytest.approx(b.n_side * b.side_step)
    assert b.slide(tl["side_end"])[0] == pytest.approx(b.n_side * b.side_step)
    # the hand contact: on the logged frame, z along the window normal into the robot (-x)
    assert b.hand.frame == b.log_hand_frames[b.hand_side] == b.hand_frame
    assert b.hand_frame in b.contact_frames()
    assert isinstance(b.hand, (PlaneContact, PointContact)) and not b.hand.internal_force_choice
    np.testing.assert_allclose(b.R_hand[:, 2], [-1.0, 0.0, 0.0], atol=1e-6)
    # the wiping pose is reachable: the IK posture puts the fingertips on the window centre
    q = talos.q_nominal.copy()
    q[:2] += 0.5 * (b.plan_a.final_left[:2] + b.plan_a.final_right[:2]) - 0.5 * (
        b.sole0["left"].translation[:2] + b.sole0["right"].translation[:2])
    m = talos.model
    iq = [m.joints[m.getJointId(f"arm_right_{i}_joint")].idx_q for i in range(1, 8)]
    q[iq] = b.arm_wipe
    d = m.createData()
    pin.framesForwardKinematics(m, d, q)
    np.testing.assert_allclose(d.oMf[m.getFrameId(b.hand_frame)].translation, b.p_center, atol=1e-4)


def test_fingertip_frame_is_on_the_pads(talos):
    """The profile's fingertip frame: 0.1516 m down the gripper's -z, same axes."""
    for side in ("left", "right"):
        g = talos.placement(f"gripper_{side}_base_link")
        f = talos.placement(f"gripper_{side}_fingertips")
        np.testing.assert_allclose(f.rotation, g.rotation, atol=1e-12)
        np.testing.assert_allclose(g.actInv(f).translation, [0.0, 0.0, -0.1516], atol=1e-12)


@pytest.mark.parametrize("kind", ["point", "plane"])
def test_moving_contact_reference(talos, random_state, kind):
    r = talos
    q, v, _ = random_state(r, 5)
    r.update(q, v)
    frame = r.hand("right")
    c = PointContact(frame, kp=30.0, kd=7.0) if kind == "point" else PlaneContact(frame, 0.1, 0.1, kp=30.0, kd=7.0)
    c.anchor(r)
    fixed = c.terms(r)
    M = r.placement(frame)
    vel = np.array([0.1, -0.2, 0.3, 0.4, -0.5, 0.6])
    acc = np.array([1.0, 2.0, -3.0, -0.1, 0.2, 0.3])
    c.set_reference(M, vel, acc)  # same placement: e = 0, as at the anchor
    moving = c.terms(r)
    R = M.rotation
    local = np.r_[R.T @ vel[:3], R.T @ vel[3:]][c.rows]
    local_a = np.r_[R.T @ acc[:3], R.T @ acc[3:]][c.rows]
    # drift' = J̇v + kp e + kd (J v - v_ref) - a_ref
    np.testing.assert_allclose(moving.drift, fixed.drift - 7.0 * local - local_a, atol=1e-12)
    np.testing.assert_allclose(moving.J, fixed.J)
    # the feed-forward acts without gains too; anchor() returns to a fixed contact
    c0 = PointContact(frame)
    c0.anchor(r)
    base = c0.terms(r).drift
    c0.set_reference(M, acceleration=acc)
    np.testing.assert_allclose(c0.terms(r).drift, base - np.r_[R.T @ acc[:3]], atol=1e-12)
    c0.anchor(r)
    assert c0.ref_velocity is None and c0.ref_acceleration is None
    np.testing.assert_allclose(c0.terms(r).drift, base, atol=1e-12)


def test_internal_force_choice_flag(talos):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    lx, ly = r.sole_size
    feet = [PlaneContact(r.foot(s), lx, ly) for s in ("left", "right")]
    hand = PlaneContact(r.hand("right"), 0.03, 0.06)
    two = internal_force_rows(r, feet)
    three = internal_force_rows(r, [*feet, hand])
    assert two.shape == (4, 12) and three.shape[0] == 6
    hand.internal_force_choice = False
    out = internal_force_rows(r, [*feet, hand])
    assert out.shape == (4, 18)
    np.testing.assert_allclose(out[:, :12], two, atol=1e-12)  # the feet's V.A rows, as without the hand
    assert not out[:, 12:].any()
    assert internal_force_rows(r, [feet[0], hand]).shape == (0, 12)  # one taking part: no rows


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_first_second_logs_the_fingertip_before_the_wall(controller, first_second):
    """(Its determinism is tests/test_behaviours.py's, on the same run.)"""
    a = first_second("wipe_window", controller)
    assert a.log.failure is None and a.log.n == 1000
    assert not a.log.fell
    # the hand is logged at the fingertip frame, and the wall is in the scene but not touched yet
    assert a.log.frames["hand_right"] == "gripper_right_fingertips"
    assert not a.log.touch["hand_right"].any() and not a.log.planned["hand_right"].any()
    out = a.outcome
    assert "normal_force_rms_error_n" in out.metrics


def test_hand_contact_by_role(talos):
    """A plane on a hand with a fingertip-pad frame in its profile (Talos), else a point with the
    orientation task (g1: its rubber hand has no collision geometry, the pane touches the wrist
    link's mesh); a hand_contact not among the choices is a ConfigError naming them."""
    cls = load_behaviour("wipe_window")
    talos.update(talos.q_nominal, np.zeros(talos.nv))  # a behaviour is built on a robot at rest (as the runner's)
    t = cls(talos)
    assert t.hand_contact == "plane" and isinstance(t.hand, PlaneContact)
    g1 = load_robot("g1")
    b = cls(g1)
    assert b.hand_contact == "point" and type(b.hand) is PointContact
    assert b.hand_frame not in {f.name for f in g1.profile.extra_frames}

    class Flat(cls):  # type: ignore[misc, valid-type]
        hand_contact = "flat"

    with pytest.raises(ConfigError, match=r"hand_contact must be one of \('auto', 'plane', 'point'\)"):
        Flat(load_robot("g1"))


def test_g1_wiping_pose_reaches_the_window_with_the_arm_off_its_limits():
    """g1's wiping pose: the IK puts its hand tip on the scaled window centre, tip z along the
    pane's normal, every arm joint 0.3 rad or more inside its limits (room to wipe and slide)."""
    g1 = load_robot("g1")
    b = load_behaviour("wipe_window")(g1)
    m = g1.model
    names = [g1.joint_names[i] for i in b.arm_idx]
    iq = np.array([m.joints[m.getJointId(j)].idx_q for j in names])
    q = g1.q_nominal.copy()
    q[:2] += 0.5 * (b.plan_a.final_left[:2] + b.plan_a.final_right[:2]) - 0.5 * (
        b.sole0["left"].translation[:2] + b.sole0["right"].translation[:2])
    q[iq] = b.arm_wipe
    d = m.createData()
    pin.framesForwardKinematics(m, d, q)
    M = d.oMf[m.getFrameId(b.hand_frame)]
    np.testing.assert_allclose(M.translation, b.p_center, atol=1e-4)
    np.testing.assert_allclose(M.rotation[:, 2], [-1.0, 0.0, 0.0], atol=1e-4)
    margin = np.minimum(b.arm_wipe - m.lowerPositionLimit[iq], m.upperPositionLimit[iq] - b.arm_wipe)
    assert margin.min() > 0.3, dict(zip(names, margin, strict=True))
    # the window lies within the wall, the wiping centre on it
    (wall,) = b.props()
    y0, y1, z0, z1 = wall.window_bounds()
    assert y0 < b.p_center[1] < y1 and z0 < b.p_center[2] < z1 and b.p_center[0] == wall.x
