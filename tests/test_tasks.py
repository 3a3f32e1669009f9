"""The built-in tasks' terms against their definitions, written out independently.

ComTask and PostureTask take the robot's terms through views where their coordinates are
contiguous and through index arrays elsewhere; both give, to the last bit, the definition
f* = ẍ_ref + Kd ė + Kp e with J and J̇v the selected rows. FrameTask's own lean path is
checked against the protocol path in test_custom_task.py. The references' per-step fast paths (a
rotation-position pair, a float64 array stored in place) against the general ones.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc


@pytest.fixture(scope="module")
def state(talos):
    rng = np.random.default_rng(3)
    q = pin.integrate(talos.model, talos.q_nominal, 0.1 * rng.standard_normal(talos.nv))
    talos.update(q, 0.3 * rng.standard_normal(talos.nv))
    return talos, rng


@pytest.mark.parametrize("axes", [None, "xy", "z", "xz"])
def test_com_task_terms_equal_the_definition(state, axes):
    robot, rng = state
    task = wbc.ComTask(axes=axes, kp=30.0, kd=7.0)
    task.set_reference(robot.com + 0.05 * rng.standard_normal(3), rng.standard_normal(3), rng.standard_normal(3))
    idx = [0, 1, 2] if axes is None else ["xyz".index(a) for a in axes]
    tt = task.terms(robot)
    e = (task.ref_pos - robot.com)[idx]
    de = (task.ref_vel - robot.Jcom @ robot.v)[idx]
    np.testing.assert_array_equal(tt.J, robot.Jcom[idx])
    np.testing.assert_array_equal(tt.drift, robot.com_drift[idx])
    np.testing.assert_array_equal(tt.f_star, task.ref_acc + task.kd * de + task.kp * e)
    assert tt.f_star.shape == (len(idx),)


@pytest.mark.parametrize("joints", [None, ["arm_left_4_joint", "arm_left_5_joint"],
                                    ["head_1_joint", "arm_left_4_joint", "arm_right_4_joint"]])
def test_posture_task_terms_equal_the_definition(state, joints):
    robot, rng = state
    task = wbc.PostureTask(robot, joints=joints, kp=20.0, kd=3.0)
    task.set_reference(task.ref_pos + 0.1 * rng.standard_normal(task.dim), rng.standard_normal(task.dim),
                       rng.standard_normal(task.dim))
    names = robot.joint_names if joints is None else joints
    ja = np.array([robot.joint_names.index(j) for j in names])
    iq, iv = robot.nq - robot.na + ja, robot.n_base + ja
    tt = task.terms(robot)
    e, de = task.ref_pos - robot.q[iq], task.ref_vel - robot.v[iv]
    np.testing.assert_array_equal(tt.J, robot.S[ja])
    np.testing.assert_array_equal(tt.f_star, task.ref_acc + task.kd * de + task.kp * e)
    # the drift is a shared zero: read-only, so that no caller can change it for the next steps
    np.testing.assert_array_equal(tt.drift, np.zeros(task.dim))
    assert task.terms(robot).drift is tt.drift and not tt.drift.flags.writeable
    with pytest.raises(ValueError):
        tt.drift[0] = 1.0


def test_terms_are_fresh_each_step(state):
    """f* is a new array each call (callers may keep it), not a buffer reused by the task."""
    robot, _ = state
    for task in (wbc.ComTask(), wbc.PostureTask(robot), wbc.FrameTask(robot.profile.torso, "orientation")):
        a, b = task.terms(robot).f_star, task.terms(robot).f_star
        assert a is not b and not np.shares_memory(a, b)
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("kp, kd", [(np.nan, None), (-1.0, None), (np.inf, None), ([1.0, 2.0], None),
                                    ("x", None), (5.0, -2.0), (5.0, [1.0, np.nan, 1.0])])
def test_bad_gains_raise_and_leave_the_gains_as_they_were(kp, kd):
    task = wbc.ComTask(kp=30.0, kd=7.0)
    with pytest.raises(wbc.ConfigError, match="kp|kd"):
        task.set_gains(kp, kd)
    np.testing.assert_array_equal(task.kp, [30.0] * 3)
    np.testing.assert_array_equal(task.kd, [7.0] * 3)
    task.set_gains([10.0, 20.0, 40.0])
    np.testing.assert_array_equal(task.kd, 2.0 * np.sqrt([10.0, 20.0, 40.0]))


def test_frame_task_takes_a_rotation_position_pair(state):
    """A (rotation, position) pair is the same reference as the pin.SE3 of them, written into the
    task's own placement and arrays (its revision stays); a pair of other shapes is refused."""
    robot, rng = state
    R, p = pin.SE3.Random().rotation, rng.standard_normal(3)
    v, a = rng.standard_normal(6), rng.standard_normal(6)
    by_se3, by_pair = (wbc.FrameTask(robot.profile.torso, "pose") for _ in range(2))
    by_se3.set_reference(pin.SE3(R, p), velocity=v, acceleration=a)
    held, rev = by_pair.ref, by_pair.revision
    by_pair.set_reference((R, p), velocity=v, acceleration=a)
    assert by_pair.ref is held and by_pair.revision == rev
    np.testing.assert_array_equal(by_pair.ref.homogeneous, by_se3.ref.homogeneous)
    np.testing.assert_array_equal(by_pair.ref_twist, by_se3.ref_twist)
    np.testing.assert_array_equal(by_pair.ref_acc, by_se3.ref_acc)
    with pytest.raises(wbc.ConfigError, match="rotation, position"):
        by_pair.set_reference((p, R))


def test_references_stored_in_place_and_checked(state):
    """The per-step fast paths (a float64 array of the right shape) write into the task's own
    arrays and leave its revision; anything else still goes through the checks."""
    robot, rng = state
    com, force = wbc.ComTask(axes="xz"), wbc.ContactForceTask(wbc.PlaneContact(robot.foot("left"), 0.2, 0.1))
    held = (com.ref_pos, com.ref_acc, force.wrench)
    rev = (com.revision, force.revision)
    a, w = rng.standard_normal(3), rng.standard_normal(6)
    com.set_reference(rng.standard_normal(3), None, a)
    force.set_reference(w)
    assert all(x is y for x, y in zip((com.ref_pos, com.ref_acc, force.wrench), held, strict=True))
    assert (com.revision, force.revision) == rev
    np.testing.assert_array_equal(com.ref_acc, a[[0, 2]])
    np.testing.assert_array_equal(force.wrench, w)
    for bad in (np.zeros(5), np.zeros(6, dtype=np.float32)[:5], [1.0, 2.0]):
        with pytest.raises(wbc.ConfigError, match="wrench must have 6 values"):
            force.set_reference(bad)
    force.set_reference(np.arange(6))  # integers: converted by the general path
    np.testing.assert_array_equal(force.wrench, np.arange(6.0))


@pytest.mark.parametrize("axes", [None, "xz"])
def test_com_follow_equals_set_reference(axes):
    """ComTask.follow(traj, t) stores what set_reference(*traj(t)) stores, to the bit: in place
    (the same arrays, the revision kept) where the task controls all three axes, by
    set_reference's own checks (the selected acceleration) where it does not."""
    from wbc.trajectories import PiecewiseMinJerk

    traj = PiecewiseMinJerk([0.0, 0.4, 1.1], [[0.0, 0.1, 0.85], [0.05, -0.1, 0.8], [0.1, 0.0, 0.9]])
    a, b = wbc.ComTask(axes=axes), wbc.ComTask(axes=axes)
    a.set_reference(np.zeros(3))
    held, rev = (a.ref_pos, a.ref_vel, a.ref_acc), a.revision
    for t in (0.0, 0.2, 0.63, 1.5):
        a.follow(traj, t)
        b.set_reference(*traj(t))
        for name in ("ref_pos", "ref_vel", "ref_acc"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), (name, t)
    if axes is None:
        assert all(x is y for x, y in zip((a.ref_pos, a.ref_vel, a.ref_acc), held, strict=True))
        assert a.revision == rev
    else:
        assert a.ref_acc.shape == (2,)


@pytest.mark.parametrize("mode", ["pose", "position"])
@pytest.mark.parametrize("make", ["piecewise", "swing"])
def test_frame_follow_equals_set_reference(state, mode, make):
    """FrameTask.follow(traj, t, R) stores what set_reference((R, p), [v; 0], [a; 0]) with
    p, v, a = traj(t) stores, to the bit, over angular rates left non-zero by an earlier
    reference: a pose task in place (the same placement and arrays, the revision kept), a
    position task by set_reference's own checks (the selected acceleration)."""
    from wbc.trajectories import PiecewiseMinJerk, swing_trajectory

    robot, rng = state
    traj = (PiecewiseMinJerk([0.0, 0.4, 1.1], [[0.0, 0.1, 0.05], [0.05, -0.1, 0.2], [0.1, 0.0, 0.1]])
            if make == "piecewise" else swing_trajectory([0.0, 0.1, 0.0], [0.3, 0.1, 0.05], 0.2, 0.8, 0.06))
    a, b = (wbc.FrameTask(robot.foot("left"), mode) for _ in range(2))
    for task in (a, b):
        task.set_reference(pin.SE3.Random(), velocity=rng.standard_normal(6), acceleration=rng.standard_normal(6))
    held, rev = (a.ref, a.ref_twist, a.ref_acc), a.revision
    zero = np.zeros(3)
    for t in (0.0, 0.2, 0.63, 0.95, 1.5):
        R = pin.SE3.Random().rotation
        a.follow(traj, t, R)
        p, v, acc = traj(t)
        b.set_reference((R, p), velocity=np.concatenate((v, zero)), acceleration=np.concatenate((acc, zero)))
        assert a.ref.homogeneous.tobytes() == b.ref.homogeneous.tobytes(), t
        for name in ("ref_twist", "ref_acc"):
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), (name, t)
        np.testing.assert_array_equal(a.ref.rotation, R)
        np.testing.assert_array_equal(a.ref.translation, p)
    assert a.ref is held[0]
    if mode == "pose":
        assert all(x is y for x, y in zip((a.ref, a.ref_twist, a.ref_acc), held, strict=True))
        assert a.revision == rev
    else:
        assert a.ref_acc.shape == (3,)
