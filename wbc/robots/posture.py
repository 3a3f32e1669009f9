"""A standing posture by inverse kinematics, for a robot described from its model.

:func:`standing_posture` starts from the SRDF's reference posture when there is one, otherwise
from the neutral posture with the knees bent (:data:`KNEE_BEND`) and the arms turned out
(:data:`ARM_OUT`); then :func:`stance_ik` puts the soles flat on the ground z = 0 (keeping their
yaw), the centre of mass over the middle of the soles at the height it has, and the base
upright, every joint kept within its limits. A robot whose limits leave no such stance gets
the reason (:func:`standing_posture`'s third value), which the behaviours on feet refuse.
:func:`stance_ik` is the Newton solve that :mod:`wbc.motion.ik` also offers.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

#: knee flexion [rad] given to straight legs before the stance solve
KNEE_BEND = 0.4
#: shoulder roll [rad] that turns each arm away from the body
ARM_OUT = 0.15
#: how far inside its limits [rad] a derived posture keeps each joint (:func:`limit_margin`)
LIMIT_MARGIN = 0.01
#: largest step [rad, m] of a bounded stance solve's iteration (a damped Newton)
MAX_STEP = 0.1
#: largest sole error [m, rad] and horizontal CoM error [m] of a posture that stands
STANCE_TOLERANCE = 1e-6


def stance_ik(model, data, q: np.ndarray, cols: np.ndarray, feet: Sequence[int], targets: Sequence[pin.SE3],
              com_target: np.ndarray, R_base: np.ndarray, iters: int = 30, bounded: bool = False) -> np.ndarray:
    """Configuration with the soles on ``targets``, the CoM on ``com_target`` and the base rotation
    ``R_base``, moving only the velocity columns ``cols`` (Newton with least squares).

    Args:
        model, data: pinocchio model and a data of it (overwritten).
        q: (nq,) start configuration (not modified).
        cols: velocity indices that may move (the base and the legs: 6 + 12 for a humanoid,
            so that the 6 per sole + 3 CoM + 3 base-rotation equations are square).
        feet: frame ids of the soles; targets: their placements (world).
        com_target: (3,) [m]; R_base: (3, 3) base rotation in the world.
        iters: Newton iterations at most; stops once the error norm is below 1e-11 or the
            step's below 1e-13.
        bounded: keep the joints of ``cols`` within their limits less :func:`limit_margin`
            (clamped steps of at most :data:`MAX_STEP`): a joint a step takes past one is
            clamped there and held until the step with every joint would move it back inside;
            while a joint is held the CoM height's equation is dropped (the height ends where
            the others leave it), so that a joint held at its limit costs the height, not the
            soles.

    Errors (in this order): ``log6(oMf⁻¹ T)`` per sole (LOCAL frame), ``c* − c``, ``log3(R_bᵀ R*)``.
    """
    cols = np.asarray(cols, dtype=int)
    lo, hi, iq = _bounds(model, cols)
    free = np.ones(len(cols), dtype=bool)
    k_z = 6 * len(feet) + 2  # the CoM height's row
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
        if not bounded:
            dv[cols] = np.linalg.lstsq(J[:, cols], e, rcond=None)[0]
        else:  # a joint held at a limit is let go when the step with every joint moves it inwards
            step = np.linalg.lstsq(J[:, cols], e, rcond=None)[0]
            free |= np.where(q[iq] <= lo, step > 0, step < 0)
            rows = np.arange(len(e)) if free.all() else np.r_[0:k_z, k_z + 1:len(e)]  # the CoM height dropped
            dv[cols[free]] = np.linalg.lstsq(J[np.ix_(rows, cols[free])], e[rows], rcond=None)[0]
            dv *= min(1.0, MAX_STEP / max(float(np.max(np.abs(dv))), 1e-300))
        q = pin.integrate(model, q, dv)
        if bounded:
            past = np.isfinite(lo) & ((q[iq] < lo) | (q[iq] > hi))
            q[iq[past]] = np.clip(q[iq[past]], lo[past], hi[past])
            free &= ~past
        if np.linalg.norm(e) < 1e-11 or np.linalg.norm(dv) < 1e-13:
            break
    return q


def limit_margin(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """How far inside its limits [rad] a derived posture keeps a joint: :data:`LIMIT_MARGIN`, at
    most a tenth of the joint's range."""
    return np.minimum(LIMIT_MARGIN, 0.1 * (hi - lo))


def _bounds(model, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lower, upper, configuration index) of each velocity column, less :func:`limit_margin`;
    -inf/inf for a column that is not a one-coordinate joint's (the base)."""
    lo, hi, iq = np.full(len(cols), -np.inf), np.full(len(cols), np.inf), np.zeros(len(cols), dtype=int)
    for jm in model.joints[1:]:
        if jm.nq == 1 and jm.nv == 1 and jm.idx_v in cols:
            k = int(np.flatnonzero(cols == jm.idx_v)[0])
            a, b = model.lowerPositionLimit[jm.idx_q], model.upperPositionLimit[jm.idx_q]
            if np.isfinite(a) and np.isfinite(b):
                m = limit_margin(a, b)
                lo[k], hi[k], iq[k] = a + m, b - m, jm.idx_q
    return lo, hi, iq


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


def standing_posture(robot, q_start: np.ndarray | None = None) -> tuple[np.ndarray, list[str], str]:
    """A standing configuration (nq,) of ``robot`` (a RobotModel with feet, for a free-flyer base),
    notes on how it was found, and why it does not stand ('' when it does); see the module
    docstring. From ``q_start`` (nq,) when given; when the solve from there does not converge
    (residual above 1e-8), from the neutral posture. Every joint ends within its limits
    (:func:`limit_margin` inside them); when no posture there has the soles and the CoM within
    :data:`STANCE_TOLERANCE` of their targets, the reason names the joints held at their limits."""
    q, notes, (err, held) = _stand(robot, q_start)
    if q_start is not None and err > 1e-8:
        q2, more, (err2, held2) = _stand(robot, None)
        notes = [f"from the SRDF posture: {notes[-1]}; from the neutral one instead"] + more
        if err2 <= err:
            q, err, held = q2, err2, held2
        else:
            notes.append("the SRDF posture's solve kept (closer)")
    if err <= STANCE_TOLERANCE:
        return q, notes, ""
    return q, notes, (f"has no flat-soled stance within its joint limits (the stance IK leaves the soles or the "
                      f"CoM {err:.2g} m or rad off, {', '.join(held) or 'no joint'} at their limits)")


def _stand(robot, q_start: np.ndarray | None) -> tuple[np.ndarray, list[str], tuple[float, list[str]]]:
    """The stance IK from ``q_start`` (None: the neutral posture, knees bent, arms out): q (nq,),
    notes, and (the residual, the joints held at their limits) of :func:`_stance_note`."""
    m = robot.model
    d = m.createData()
    notes: list[str] = []
    feet = [robot.frame_id(robot.foot(s)) for s in ("left", "right")]
    q = pin.neutral(m) if q_start is None else q_start.copy()
    moved = _into_limits(m, q)
    if moved:
        notes.append(f"{moved} joints of the start posture moved inside their limits")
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
    q = stance_ik(m, d, q, cols, feet, targets, com, R_base, iters=100, bounded=True)
    note, err, held = _stance_note(robot, d, q, feet, targets, com, cols)
    return q, notes + [note], (err, held)


def _into_limits(model, q: np.ndarray) -> int:
    """Move each joint coordinate of ``q`` beyond its limits to :func:`limit_margin` inside them
    (in place); how many moved."""
    iq = np.arange(7, model.nq)
    lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
    m = limit_margin(lo, hi)
    out = (q[iq] < lo) | (q[iq] > hi)
    q[iq[out]] = np.clip(q[iq[out]], (lo + m)[out], (hi - m)[out])
    return int(out.sum())


def _stance_note(robot, d, q: np.ndarray, feet: Sequence[int], targets: Sequence[pin.SE3], com: np.ndarray,
                 cols: np.ndarray) -> tuple[str, float, list[str]]:
    """(``stance IK residual <r>``, with the CoM height given up [mm] and the leg joints held at
    their limits if any; r: the largest sole error [m, rad] and horizontal CoM error [m];
    the names of the joints held)."""
    m = robot.model
    pin.framesForwardKinematics(m, d, q)
    err = max(float(np.linalg.norm(pin.log6(d.oMf[f].actInv(T)).vector)) for f, T in zip(feet, targets, strict=True))
    c = pin.centerOfMass(m, d, q)
    err = max(err, float(np.linalg.norm(c[:2] - com[:2])))
    note = f"stance IK residual {err:.1e}"
    if abs(c[2] - com[2]) > 1e-6:
        note += f", CoM {1e3 * (c[2] - com[2]):+.0f} mm in height"
    lo, hi, iq = _bounds(m, cols)
    name = {m.joints[j].idx_q: m.names[j] for j in range(1, m.njoints)}
    held = [name[i] for i, a, b in zip(iq, lo, hi, strict=True) if np.isfinite(a) and min(q[i] - a, b - q[i]) < 1e-9]
    if held:
        note += f", held at their limits: {', '.join(held)}"
    return note, err, held
