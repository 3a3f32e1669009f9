"""A standing posture by inverse kinematics, for a robot described from its model.

:func:`standing_posture` starts from the SRDF's reference posture when there is one, otherwise
from the neutral posture with the knees bent (:data:`KNEE_BEND`) and the arms turned out
(:data:`ARM_OUT`); then :func:`stance_ik` puts the soles flat on the ground z = 0 (keeping their
yaw), the centre of mass over the middle of the soles at the height it has, and the base
upright. :func:`stance_ik` is the Newton solve that :mod:`wbc.motion.ik` also offers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

#: knee flexion [rad] given to straight legs before the stance solve
KNEE_BEND = 0.4
#: shoulder roll [rad] that turns each arm away from the body
ARM_OUT = 0.15


def stance_ik(model, data, q: np.ndarray, cols: np.ndarray, feet: Sequence[int], targets: Sequence[pin.SE3],
              com_target: np.ndarray, R_base: np.ndarray, iters: int = 30) -> np.ndarray:
    """Configuration with the soles on ``targets``, the CoM on ``com_target`` and the base rotation
    ``R_base``, moving only the velocity columns ``cols`` (Newton with least squares).

    Args:
        model, data: pinocchio model and a data of it (overwritten).
        q: (nq,) start configuration (not modified).
        cols: velocity indices that may move (the base and the legs: 6 + 12 for a humanoid,
            so that the 6 per sole + 3 CoM + 3 base-rotation equations are square).
        feet: frame ids of the soles; targets: their placements (world).
        com_target: (3,) [m]; R_base: (3, 3) base rotation in the world.
        iters: Newton iterations at most; stops once the error norm is below 1e-11.

    Errors (in this order): ``log6(oMf⁻¹ T)`` per sole (LOCAL frame), ``c* − c``, ``log3(R_bᵀ R*)``.
    """
    for _ in range(iters):
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        c = pin.centerOfMass(model, data, q)
        Rb = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
        e = np.concatenate([pin.log6(data.oMf[f].actInv(T)).vector for f, T in zip(feet, targets, strict=True)]
                           + [com_target - c, pin.log3(Rb.T @ R_base)])
        J = np.vstack([pin.getFrameJacobian(model, data, f, pin.ReferenceFrame.LOCAL) for f in feet]
                      + [pin.jacobianCenterOfMass(model, data, q), np.eye(3, model.nv, 3)])
        dv = np.zeros(model.nv)
        dv[cols] = np.linalg.lstsq(J[:, cols], e, rcond=None)[0]
        q = pin.integrate(model, q, dv)
        if np.linalg.norm(e) < 1e-11:
            break
    return q


def _chain(model, frame_id: int, after: int = 0) -> list[int]:
    """Model joint ids (>= 2) moving the frame, after joint ``after``'s support."""
    sup = set(model.supports[model.frames[frame_id].parentJoint])
    sup -= set(model.supports[after]) if after else set()
    return sorted(j for j in sup if j >= 2)


def _turn(model, q: np.ndarray, j: int, want: float) -> None:
    """Set joint j to ``want`` [rad], clipped into the middle 90 % of its range."""
    jm = model.joints[j]
    lo, hi = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
    mid, half = (lo + hi) / 2, 0.45 * (hi - lo)
    q[jm.idx_q] = float(np.clip(want, mid - half, mid + half)) if np.isfinite(lo + hi) else want


def _arm_out(model, q: np.ndarray, chain: list[int], hand: int, forward: np.ndarray, out: np.ndarray) -> None:
    """Turn the first joint of the arm ``chain`` whose axis is along ``forward`` by :data:`ARM_OUT`,
    the way that moves the hand frame along ``out`` (3,)."""
    data = model.createData()
    pin.computeJointJacobians(model, data, q)
    pin.framesForwardKinematics(model, data, q)
    Jh = pin.getFrameJacobian(model, data, hand, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    for j in chain:
        jm = model.joints[j]
        if jm.nv != 1 or jm.nq != 1:
            continue
        a = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.WORLD)[3:, jm.idx_v]
        if abs(a @ forward) < 0.9:
            continue
        s = 1.0 if Jh[:, jm.idx_v] @ out > 0 else -1.0
        _turn(model, q, j, q[jm.idx_q] + s * ARM_OUT)
        return


def standing_posture(robot, q_start: np.ndarray | None = None) -> tuple[np.ndarray, list[str]]:
    """A standing configuration (nq,) of ``robot`` (a RobotModel with feet, for a free-flyer base)
    and notes on how it was found; see the module docstring. From ``q_start`` (nq,) when given;
    when the solve from there does not converge (residual above 1e-8), from the neutral posture."""
    q, notes = _stand(robot, q_start)
    if q_start is not None and _residual(notes) > 1e-8:
        q, more = _stand(robot, None)
        notes = [f"from the SRDF posture: {notes[-1]}; from the neutral one instead"] + more
    return q, notes


def _residual(notes: list[str]) -> float:
    return float(notes[-1].split("residual ")[1].split(",")[0])


def _stand(robot, q_start: np.ndarray | None) -> tuple[np.ndarray, list[str]]:
    m = robot.model
    d = m.createData()
    notes: list[str] = []
    feet = [robot.frame_id(robot.foot(s)) for s in ("left", "right")]
    q = pin.neutral(m) if q_start is None else q_start.copy()
    if q_start is None:
        from .derive import _knee

        pin.computeJointJacobians(m, d, q)
        pin.framesForwardKinematics(m, d, q)
        R0 = d.oMf[feet[0]].rotation
        forward, left = R0[:, 0], R0[:, 1]  # the sole frame's axes: x forward, y left
        for fid in feet:
            k = _knee(m, d, _chain(m, fid), left)
            if k is None:
                notes.append("no knee found to bend")
                continue
            jm = m.joints[k]
            lo, hi = m.lowerPositionLimit[jm.idx_q], m.upperPositionLimit[jm.idx_q]
            _turn(m, q, k, q[jm.idx_q] + (KNEE_BEND if hi > -lo else -KNEE_BEND))  # to the wider side
        torso = m.frames[robot.frame_id(robot.profile.torso)].parentJoint
        for side in robot.profile.hands:
            hid = robot.frame_id(robot.hand(side))
            _arm_out(m, q, _chain(m, hid, torso), hid, forward, left if side == "left" else -left)
    # face +x: turn the base about z so that the soles' forward axis is the world's x
    pin.framesForwardKinematics(m, d, q)
    f0 = d.oMf[feet[0]].rotation[:, 0]
    Rz = pin.rpy.rpyToMatrix(0.0, 0.0, -np.arctan2(f0[1], f0[0]))
    R_base = Rz @ pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    q[3:7] = pin.Quaternion(R_base).coeffs()
    q[:3] = Rz @ q[:3]
    pin.framesForwardKinematics(m, d, q)
    targets = []
    for fid in feet:
        M = d.oMf[fid]
        yaw = np.arctan2(M.rotation[1, 0], M.rotation[0, 0])
        targets.append(pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, yaw), np.r_[M.translation[:2], 0.0]))
    z_low = min(d.oMf[f].translation[2] for f in feet)
    c = pin.centerOfMass(m, d, q)
    com = np.r_[(targets[0].translation[:2] + targets[1].translation[:2]) / 2, c[2] - z_low]
    legs = sorted({m.joints[j].idx_v for f in feet for j in _chain(m, f)})
    cols = np.r_[np.arange(6), legs].astype(int)
    q = stance_ik(m, d, q, cols, feet, targets, com, R_base, iters=100)
    pin.framesForwardKinematics(m, d, q)
    err = max(float(np.linalg.norm(pin.log6(d.oMf[f].actInv(T)).vector)) for f, T in zip(feet, targets, strict=True))
    err = max(err, float(np.linalg.norm(pin.centerOfMass(m, d, q) - com)))
    iq = np.arange(7, m.nq)
    out = int(np.sum((q[iq] < m.lowerPositionLimit[iq] - 1e-9) | (q[iq] > m.upperPositionLimit[iq] + 1e-9)))
    notes.append(f"stance IK residual {err:.1e}" + (f", {out} joints beyond their limits" if out else ""))
    return q, notes
