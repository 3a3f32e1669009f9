"""Postures by inverse kinematics, and the joint chains of a robot's limbs.

These solve for a configuration once (a behaviour's initial posture, a posture reference, a
quasi-static analysis), not in the control loop. All are deterministic Newton / damped
least-squares iterations on pinocchio's kinematics; each states its error measure and stopping
rule. Configurations are pinocchio's ``q`` (nq,) with a free-flyer base ``[x, y, z, qx, qy, qz,
qw, joints]``; velocity-space steps ``dv`` (nv,) are integrated with ``pin.integrate``.

The limbs are found from the robot's description, not from joint names: the joints of a leg are
those that move its sole frame (:func:`chain_joints` on ``robot.foot(side)``), the joints of an
arm those that move its hand frame but not the torso frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from ..errors import ConfigError
from ..robots.posture import stance_ik  # noqa: F401  (one implementation, offered here too)

SIDES = ("left", "right")


def chain_joints(robot, frame: str, *, after: str | None = None) -> list[int]:
    """Indices into ``robot.joint_names`` of the joints that move ``frame``, in tree order.

    ``after``: leave out the joints that also move this frame (an arm: the hand's chain after
    the torso). The free-flyer base is never included. Raises ``UnknownNameError`` for a frame
    not in the model.
    """
    m = robot.model
    chain = set(m.supports[m.frames[robot.frame_id(frame)].parentJoint])
    if after is not None:
        chain -= set(m.supports[m.frames[robot.frame_id(after)].parentJoint])
    first = m.njoints - len(robot.joint_names)  # model joint index of joint_names[0]
    return sorted(j - first for j in chain if j >= first)


def leg_joints(robot) -> list[int]:
    """Indices into ``robot.joint_names`` of both legs' joints (those moving a sole), in tree order."""
    return sorted(set(chain_joints(robot, robot.foot("left"))) | set(chain_joints(robot, robot.foot("right"))))


def arm_joints(robot, side: str, frame: str | None = None) -> list[int]:
    """Indices into ``robot.joint_names`` of one arm (the joints moving ``frame``, default the
    side's hand frame, that do not move the torso frame), in tree order."""
    if side not in SIDES:
        raise ConfigError(f"side must be one of {SIDES}, got {side!r}")
    return chain_joints(robot, frame or robot.hand(side), after=robot.profile.torso)


def add_frame(robot, name: str, parent: str, xyz, R=None) -> str:
    """Add an operational frame ``name`` fixed to frame ``parent`` at ``xyz`` (3,) [m] with rotation
    ``R`` (3, 3) (default identity) in the parent frame, unless the model has it; renews
    ``robot.data``. Returns ``name``."""
    m = robot.model
    if not m.existFrame(name):
        pid = robot.frame_id(parent)
        pf = m.frames[pid]
        X = pf.placement * pin.SE3(np.eye(3) if R is None else np.asarray(R, float), np.asarray(xyz, float))
        m.addFrame(pin.Frame(name, pf.parentJoint, pid, X, pin.FrameType.OP_FRAME))
        robot.data = m.createData()
    return name


def hand_tip_frame(robot, side: str) -> str:
    """The frame a hand presses a surface with: its z axis the contact normal into the hand.

    A frame the robot's profile fixes on the hand frame (Talos's ``gripper_*_fingertips``, on the
    fingertip pads) when there is one; else ``f"{side}_hand_tip"`` is added (:func:`add_frame`)
    at the hand frame's origin, with its z axis pointing from there back to the nearest arm
    joint origin more than 1 cm away at the nominal posture (the wrist, into the hand).
    Returns the frame's name.
    """
    hand = robot.hand(side)
    prof = robot.profile
    for fr in prof.extra_frames if prof is not None else ():
        if fr.parent == hand:
            return fr.name
    name = f"{side}_hand_tip"
    if robot.model.existFrame(name):
        return name
    m, d = robot.model, robot.model.createData()
    pin.framesForwardKinematics(m, d, robot.q_nominal)
    oMh = d.oMf[robot.frame_id(hand)]
    first = m.njoints - len(robot.joint_names)
    back = None
    for j in reversed(arm_joints(robot, side)):
        back = d.oMi[j + first].translation - oMh.translation
        if np.linalg.norm(back) > 0.01:
            break
    if back is None or np.linalg.norm(back) <= 0.01:
        raise ConfigError(f"the {side} hand frame {hand!r} has no arm joint 1 cm or more from it")
    z = oMh.rotation.T @ (back / np.linalg.norm(back))  # in the hand frame
    x = np.cross([0.0, 1.0, 0.0] if abs(z[1]) < 0.9 else [1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    return add_frame(robot, name, hand, (0.0, 0.0, 0.0), np.column_stack([x, np.cross(z, x), z]))


def squat_posture(robot, com_drop: float, iters: int = 60) -> np.ndarray:
    """The nominal posture with the base lowered (orientation kept) so that the CoM drops by
    ``com_drop`` [m], the soles kept on their nominal placements by the legs.

    Alternates a Newton step on the base height (dz_com/dz_base ≈ 1) with three least-squares
    steps of the leg joints on the soles' ``log6`` errors; stops when the CoM height is within
    1e-6 m of its target and the sole error below 1e-9. Returns q (nq,).
    """
    m, d = robot.model, robot.model.createData()
    q0 = robot.q_nominal.copy()
    feet = [robot.frame_id(robot.foot(s)) for s in SIDES]
    pin.framesForwardKinematics(m, d, q0)
    targets = [pin.SE3(d.oMf[f]) for f in feet]
    z_com0 = pin.centerOfMass(m, d, q0)[2]
    q = q0.copy()
    for _ in range(iters):
        q[2] -= pin.centerOfMass(m, d, q)[2] - (z_com0 - com_drop)
        for _ in range(3):
            pin.computeJointJacobians(m, d, q)
            pin.framesForwardKinematics(m, d, q)
            e = np.concatenate([pin.log6(d.oMf[f].actInv(T)).vector for f, T in zip(feet, targets, strict=True)])
            J = np.vstack([pin.getFrameJacobian(m, d, f, pin.ReferenceFrame.LOCAL) for f in feet])
            J[:, :6] = 0.0  # move the legs only
            q = pin.integrate(m, q, np.linalg.lstsq(J, e, rcond=None)[0])
        if abs(pin.centerOfMass(m, d, q)[2] - (z_com0 - com_drop)) < 1e-6 and np.linalg.norm(e) < 1e-9:
            break
    return q


def reach_ik(robot, q0: np.ndarray, frame: str, p: np.ndarray, axis: np.ndarray, joints: Sequence[str],
             iterations: int = 300) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles putting ``frame`` at ``p`` (3,) [m] with its z axis along ``axis`` (3,, unit),
    moving only ``joints`` (names; the base and the other joints keep ``q0``).

    Damped least squares (damping 1e-4, step 0.5) on the error [p − p_f; z_f × axis] (6,) with the
    LOCAL_WORLD_ALIGNED Jacobian, each step clamped to the joint limits; stops when the error
    norm is below 1e-9. Returns (q (nq,), rotation (3, 3) of the frame reached).
    """
    m = robot.model
    d = m.createData()
    fid = robot.frame_id(frame)
    iq = np.array([m.joints[m.getJointId(j)].idx_q for j in joints])
    iv = np.array([m.joints[m.getJointId(j)].idx_v for j in joints])
    lo, hi = m.lowerPositionLimit[iq], m.upperPositionLimit[iq]
    q = q0.copy()
    for _ in range(iterations):
        pin.forwardKinematics(m, d, q)
        pin.updateFramePlacements(m, d)
        M = d.oMf[fid]
        e = np.r_[p - M.translation, np.cross(M.rotation[:, 2], axis)]
        if np.linalg.norm(e) < 1e-9:
            break
        J = pin.computeFrameJacobian(m, d, q, fid, pin.LOCAL_WORLD_ALIGNED)[:, iv]
        dq = np.linalg.solve(J.T @ J + 1e-4 * np.eye(len(iv)), J.T @ e)
        q[iq] = np.clip(q[iq] + 0.5 * dq, lo, hi)
    pin.forwardKinematics(m, d, q)
    pin.updateFramePlacements(m, d)
    return q, d.oMf[fid].rotation.copy()


def multi_contact_posture(robot, hard: Sequence[tuple[str, pin.SE3, bool]], com_ref: np.ndarray,
                          soft: Sequence[tuple[str, np.ndarray]], q_start: np.ndarray,
                          iterations: int = 500, *, level2_damping: float = 1e-6,
                          block_limits: bool = False) -> tuple[np.ndarray, float]:
    """A static posture by two-level inverse kinematics (damped, joint limits by clamping).

    Level 1 (exact up to damping 1e-8): each ``hard`` entry (frame, placement, full) puts the
    frame's origin on the placement's translation and, when ``full``, its rotation on the
    placement's rotation; the CoM on ``com_ref`` (3,) [m]. Level 2, in level 1's null space
    (damping ``level2_damping``): each ``soft`` entry (frame, R) turns the frame toward R (weight
    0.3), and the joints stay near ``q_start`` (weight 0.05). Errors in the world
    (LOCAL_WORLD_ALIGNED); a step is cut to norm 0.2; stops when the step norm is below 1e-10.

    ``block_limits``: a joint at a limit whose step points past it is taken out of both levels
    for that step (else it is only clamped after the step, and level 1 keeps asking for it).
    A larger ``level2_damping`` (1e-2) stops level 2's Gauss-Newton steps from cycling between
    two postures (measured on g1 at a ladder: a period-2 cycle of step norm 0.3-0.5, the level-1
    error stuck at 1.5 mm).

    Returns (q (nq,), the largest level-1 error of the last iteration [m or rad]). For a
    free-flyer robot (the base quaternion is renormalised at the end).
    """
    m = robot.model
    d = m.createData()
    nb = robot.nq - robot.na  # configuration entries of the base
    q = q_start.copy()
    q_reg = q_start[nb:].copy()
    hard = [(robot.frame_id(f), M, full) for f, M, full in hard]
    soft = [(robot.frame_id(f), R) for f, R in soft]
    nv, nbv = m.nv, robot.n_base
    lo, hi = m.lowerPositionLimit[nb:], m.upperPositionLimit[nb:]
    P = np.zeros((nv - nbv, nv))  # the joints' velocity columns
    P[:, nbv:] = np.eye(nv - nbv)
    for _ in range(iterations):
        pin.forwardKinematics(m, d, q)
        pin.updateFramePlacements(m, d)
        pin.computeJointJacobians(m, d, q)
        J1_rows: list[np.ndarray] = []
        e1_rows: list[np.ndarray] = []
        for fid, M, full in hard:
            J = pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)
            oMf = d.oMf[fid]
            J1_rows.append(J[:3])
            e1_rows.append(M.translation - oMf.translation)
            if full:
                J1_rows.append(J[3:])
                e1_rows.append(oMf.rotation @ pin.log3(oMf.rotation.T @ M.rotation))
        J1_rows.append(pin.jacobianCenterOfMass(m, d, q))
        e1_rows.append(com_ref - pin.centerOfMass(m, d, q))
        J2_rows: list[np.ndarray] = []
        e2_rows: list[np.ndarray] = []
        for fid, R in soft:
            oMf = d.oMf[fid]
            J2_rows.append(0.3 * pin.getFrameJacobian(m, d, fid, pin.LOCAL_WORLD_ALIGNED)[3:])
            e2_rows.append(0.3 * (oMf.rotation @ pin.log3(oMf.rotation.T @ R)))
        J2_rows.append(0.05 * P)
        e2_rows.append(0.05 * (q_reg - q[nb:]))
        J1, e1 = np.vstack(J1_rows), np.concatenate(e1_rows)
        J2, e2 = np.vstack(J2_rows), np.concatenate(e2_rows)
        dq = _two_level_step(J1, e1, J2, e2, level2_damping)
        if block_limits:
            free = np.ones(nv)
            while True:  # take the joints at a limit that the step pushes past it out, until none is
                x = q[nb:] + dq[nbv:]
                at = ((q[nb:] <= lo) & (x < lo)) | ((q[nb:] >= hi) & (x > hi))
                at &= free[nbv:] > 0
                if not at.any():
                    break
                free[nbv:][at] = 0.0
                dq = _two_level_step(J1 * free, e1, J2 * free, e2, level2_damping, free)
        n = float(np.linalg.norm(dq))
        if n > 0.2:
            dq *= 0.2 / n
        q = pin.integrate(m, q, dq)
        q[nb:] = np.clip(q[nb:], lo, hi)
        if n < 1e-10:
            break
    q[3:7] /= np.linalg.norm(q[3:7])
    return q, float(np.max(np.abs(e1)))


def _two_level_step(J1: np.ndarray, e1: np.ndarray, J2: np.ndarray, e2: np.ndarray, damping2: float,
                    free: np.ndarray | None = None) -> np.ndarray:
    """The step (nv,) of :func:`multi_contact_posture`: level 1's damped (1e-8) least-norm step
    toward e1 (J1 (n1, nv)), and in its null space level 2's damped (``damping2``) step toward
    e2 (J2 (n2, nv)). ``free`` (nv,) of 0/1: the columns that may move (J1, J2 given masked)."""
    nv = J1.shape[1]
    J1p = J1.T @ np.linalg.inv(J1 @ J1.T + 1e-8 * np.eye(J1.shape[0]))
    dq1 = J1p @ e1
    N1 = (np.eye(nv) if free is None else np.diag(free)) - J1p @ J1
    JN = J2 @ N1
    return dq1 + N1 @ (JN.T @ np.linalg.solve(JN @ JN.T + damping2 * np.eye(JN.shape[0]), e2 - J2 @ dq1))
