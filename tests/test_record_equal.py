"""The log's contact readout against a straightforward one computed here from MuJoCo.

Every step of short QP runs (stand: feet; climb_ladder: feet and grasping hands), the runner's
recorded wrenches, touches and "other body touched" flags are compared with a reference readout
written in this file: MuJoCo's ``mj_contactForce`` of each contact, turned to world axes by its
contact frame, summed over the bodies whose contacts are the frame's, its moment taken about
the frame's site and expressed in the site's axes, plus a grasp's wrench from its equality
constraint rows (found among all of MuJoCo's constraint rows by type and id). The frame
placements are compared with MuJoCo's site poses after its own kinematics pass of the state
each step starts from.
"""

import mujoco
import numpy as np
import pytest

from wbc.runner import RunConfig
from wbc.runner.loop import Loop
from wbc.runner.setup import setup


def grasp_wrench(sim, hand: str) -> np.ndarray:
    """(6,) world wrench about the hand frame's origin of the hand's grasp constraint: with
    J = K Jb (Jb the hand site's Jacobian), the wrench is K^T f over the constraint's rows."""
    m, d = sim.model, sim.data
    _, kind = sim.grasps[hand]
    eq = sim.scene.grasp_eq[(hand, kind)]
    n = d.nefc
    rows = np.flatnonzero((d.efc_type[:n] == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id[:n] == eq))
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jp, jr, sim.scene.site_id(hand))
    Jb6 = np.vstack((jp[:, :6], jr[:, :6]))
    K = np.linalg.solve(Jb6.T, d.efc_J.reshape(-1, m.nv)[rows][:, :6].T).T
    return K.T @ d.efc_force[rows]


def reference_readout(sim, frames: dict[str, str], allowed: set[str]):
    """(key -> (6,) wrench in the frame's axes, key -> touched, other body touched), from
    MuJoCo's contacts of the last step."""
    m, d = sim.model, sim.data
    robot_geom = m.geom_bodyid > 0
    f6 = np.zeros(6)
    per_contact = []  # (robot body, force (3,) world, point (3,)) on the robot
    for i in range(d.ncon):
        con = d.contact[i]
        g1, g2 = int(con.geom[0]), int(con.geom[1])
        if robot_geom[g1] == robot_geom[g2]:
            continue
        mujoco.mj_contactForce(m, d, i, f6)  # on geom2, contact frame (rows: normal, tangents)
        frame = con.frame.reshape(3, 3)
        sign = 1.0 if robot_geom[g2] else -1.0
        f, tau = sign * (f6[:3] @ frame), sign * (f6[3:] @ frame)
        per_contact.append((int(m.geom_bodyid[g2 if robot_geom[g2] else g1]), f, tau, con.pos.copy()))
    wrench, touch = {}, {}
    for key, frame in frames.items():
        bodies = sim.scene.contact_body_mask(frame, False)
        sid = sim.scene.site_id(frame)
        o, R = d.site_xpos[sid], d.site_xmat[sid].reshape(3, 3)
        f, mo = np.zeros(3), np.zeros(3)
        hit = False
        for b, fc, tc, p in per_contact:
            if bodies[b]:
                hit = True
                f += fc
                mo += tc + np.cross(p - o, fc)
        w = np.concatenate([f, mo])
        if frame in sim.grasps:
            w += grasp_wrench(sim, frame)
        wrench[key] = np.concatenate([R.T @ w[:3], R.T @ w[3:]])
        touch[key] = hit
    names = {sim.scene.body_name(b) for b, *_ in per_contact}
    return wrench, touch, bool(names - allowed)


@pytest.mark.parametrize("task, steps", [("stand", 150), ("climb_ladder", 400)])
def test_recorded_readout_equals_mujoco_reference(task, steps):
    s = setup(RunConfig(task=task, controller="qp", duration=steps * 1e-3))
    loop, log, sim = Loop(s), s.log, s.world
    allowed = set(s.recorder._allowed)
    worst = 0.0
    grasped = 0
    for i in range(s.n):
        assert loop.step(i)
        wrench, touch, other = reference_readout(sim, log.frames, allowed)
        for key, w in wrench.items():
            np.testing.assert_allclose(log.wrench[key][i], w, rtol=1e-11, atol=1e-9, err_msg=f"{key} at step {i}")
            worst = max(worst, float(np.max(np.abs(log.wrench[key][i] - w))))
            assert log.touch[key][i] == touch[key]
        assert log.other_ground_contact[i] == other
        grasped += bool(sim.grasps)
        # the single-frame readout agrees with the batched one
        key, frame = next(iter(log.frames.items()))
        np.testing.assert_array_equal(sim.contact_wrench(frame), log.wrench[key][i])
        assert sim.in_contact(frame) == log.touch[key][i]
    # the comparison saw real loads: both feet carried the robot
    fz = log.wrench["foot_left"][:, 2] + log.wrench["foot_right"][:, 2]
    assert np.median(fz) > 0.5 * s.robot_true.mass * 9.81
    if task == "climb_ladder":
        assert grasped > 0, "no step with a grasp: the grasp wrench was not compared"
    print(f"{task}: {s.n} steps, largest difference {worst:.2e} N / N·m")


def test_recorded_placements_equal_mujoco_sites():
    s = setup(RunConfig(task="stand", controller="qp", duration=0.05))
    loop, log, sim = Loop(s), s.log, s.world
    kin = mujoco.MjData(sim.model)
    for i in range(s.n):
        kin.qpos[:] = sim.data.qpos  # the state the step starts from, recorded before stepping
        mujoco.mj_kinematics(sim.model, kin)
        assert loop.step(i)
        for key, frame in log.frames.items():
            sid = sim.scene.site_id(frame)
            np.testing.assert_array_equal(log.pos[key][i], kin.site_xpos[sid])
            np.testing.assert_array_equal(log.rot[key][i], kin.site_xmat[sid].reshape(3, 3))
    log.finish()
    assert all(a.flags.c_contiguous and len(a) == s.n for a in log.pos.values())


def test_contact_readout_warm_up_covers_the_loop():
    """The kernels' warm-up compiles every specialisation a run uses (MuJoCo's contact fields
    are strided views), so that no compilation happens unannounced inside a run's loop."""
    from wbc import metrics
    from wbc.runner import run
    from wbc.sim import contact_readout as cr
    from wbc.sim import step_kernels as sk

    cr.warm_up()
    sk.warm_up()
    metrics.warm_up()
    kernels = (cr.contact_forces, cr.contact_table, cr.frame_wrenches, cr.readout, cr.measure, cr.measure_grasped,
               cr.grasp_wrench, cr.grasp_wrenches, sk.pin_state, sk.step_inputs, metrics.all_finite)
    before = [len(k.signatures) for k in kernels]
    res = run(RunConfig(task="stand", controller="qp", duration=0.05))
    assert res.log.touch["foot_left"].all()  # contacts were read
    res = run(RunConfig(task="climb_ladder", controller="qp", duration=0.05))
    assert np.abs(res.log.wrench["hand_left"][:, :3]).max() > 1.0  # a grasp's wrench was read
    assert [len(k.signatures) for k in kernels] == before


def test_recorded_com_equals_mujoco_subtree_com():
    """The log's true CoM (the world's robot model at each recorded state, filled in after the
    run) against MuJoCo's whole-robot centre of mass at the state each step started from."""
    s = setup(RunConfig(task="walk", controller="qp", duration=0.4))
    loop, log, sim = Loop(s), s.log, s.world
    kin = mujoco.MjData(sim.model)
    want = []
    for i in range(s.n):
        kin.qpos[:] = sim.data.qpos
        mujoco.mj_kinematics(sim.model, kin)
        mujoco.mj_comPos(sim.model, kin)
        want.append(kin.subtree_com[1].copy())  # body 1: the robot's root (the world is 0)
        assert loop.step(i)
    s.recorder.finish()
    np.testing.assert_allclose(log.com, np.array(want), rtol=0, atol=1e-9)
    assert np.ptp(log.com[:, 1]) > 1e-3  # the states differ (the CoM shifts over the stance foot)
