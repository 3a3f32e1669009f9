"""Vertical jumps: the trunk lean that cancels the take-off spin, and the push's feasibility.

* :func:`lean_map`: trunk pitch θ(Δz) (pelvis and torso together) that keeps the centroidal
  pitch angular momentum zero while the CoM moves vertically with the soles on the ground, a
  cubic in Δz; :func:`lean_at` evaluates it and its time derivatives along Δz(t).
* :func:`push_feasibility`: quasi-static leg torques of a :class:`~wbc.trajectories.JumpProfile`'s
  squat and push against the actuator limits, and the take-off speed the limits allow.

Both take the robot's description: its soles (``robot.foot``), its legs (the joints moving the
soles, :func:`wbc.motion.ik.leg_joints`), its limits and mass. Gravity g = 9.81 m/s² unless given.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pinocchio as pin

from .ik import SIDES, leg_joints, squat_posture, stance_ik

G = 9.81


def rot_y(th: float, out: np.ndarray | None = None) -> np.ndarray:
    """Rotation (3, 3) by ``th`` [rad] about the world y axis (pitch, forward positive for a lean).

    ``out``: a former result (a rotation about y) overwritten in place and returned: only its
    four entries that vary with ``th`` are written (a per-step caller's buffer)."""
    c, s = math.cos(th), math.sin(th)
    if out is None:
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    out[0, 0], out[0, 2], out[2, 0], out[2, 2] = c, s, -s, c
    return out


def lean_at(coef, dz: float, vz: float, az: float) -> tuple[float, float, float]:
    """θ(dz) = c1 dz + c2 dz² + c3 dz³ [rad] and its first two time derivatives along dz(t),
    given dz [m], ż [m/s] and z̈ [m/s²]. ``coef`` = (c1, c2, c3) from :func:`lean_map`: its (3,)
    array, or the three as floats (a per-step caller's, read at no cost)."""
    # Python floats: numpy's scalars cost more per operation
    c1, c2, c3 = coef.tolist() if isinstance(coef, np.ndarray) else coef
    th = dz * (c1 + dz * (c2 + dz * c3))
    d1 = c1 + dz * (2.0 * c2 + 3.0 * c3 * dz)
    d2 = 2.0 * c2 + 6.0 * c3 * dz
    return th, d1 * vz, d2 * vz * vz + d1 * az


def lean_map(robot, z_stand: float, z_low: float, n: int = 25) -> np.ndarray:
    """Trunk pitch θ(Δz) that keeps the centroidal pitch angular momentum zero while the CoM
    moves vertically from ``z_stand`` to ``z_low`` [m] with the soles on their nominal placements.

    Held upright, a vertical CoM motion swings the legs and carries pitch angular momentum,
    which a flight turns into a rotation of the whole body. With the soles fixed, the CoM x-y
    fixed and the joints other than the legs fixed, L_y = a(z, θ) ż + b(z, θ) θ̇ (by stance inverse
    kinematics, :func:`wbc.motion.ik.stance_ik`, and central differences of step 1e-5); the lean
    dθ/dz = −a / b is integrated (midpoint rule, ``n`` heights) from upright at ``z_stand`` and
    fitted by least squares with a cubic in Δz = z − z_stand. Returns its coefficients
    (c1, c2, c3) (3,) [rad/m, rad/m², rad/m³].
    """
    model = robot.model
    data = model.createData()
    q = robot.q_nominal.copy()
    cols = np.r_[np.arange(6), robot.n_base + np.array(leg_joints(robot))]
    feet = [robot.frame_id(robot.foot(s)) for s in SIDES]
    pin.framesForwardKinematics(model, data, q)
    targets = [pin.SE3(data.oMf[f]) for f in feet]
    c0 = pin.centerOfMass(model, data, q).copy()
    R0 = pin.Quaternion(q[6], q[3], q[4], q[5]).toRotationMatrix()
    h = 1e-5

    def solve(z, th, q):
        return stance_ik(model, data, q, cols, feet, targets, np.r_[c0[0], c0[1], z], rot_y(th) @ R0)

    def slope(z, th, q):  # dθ/dz = −a / b at (z, θ)
        q = solve(z, th, q)
        L = []
        for qa, qb in ((solve(z + h, th, q), solve(z - h, th, q)), (solve(z, th + h, q), solve(z, th - h, q))):
            v = pin.difference(model, qb, qa) / (2 * h)
            L.append(pin.computeCentroidalMomentum(model, data, q, v).angular[1])
        return -L[0] / L[1], q

    zs = np.linspace(z_stand, z_low, n)
    ths, th = [0.0], 0.0
    for z0, z1 in zip(zs[:-1], zs[1:], strict=True):
        k1, q = slope(z0, th, q)
        k2, _ = slope(0.5 * (z0 + z1), th + 0.5 * (z1 - z0) * k1, q)
        th += (z1 - z0) * k2
        ths.append(th)
    dz = zs - z_stand
    return np.linalg.lstsq(np.column_stack([dz, dz**2, dz**3]), np.array(ths), rcond=None)[0]


def push_feasibility(robot, profile, n: int = 40, g: float = G) -> dict:
    """Quasi-static leg torques of a jump's squat and push, against the actuator limits.

    At ``n`` instants from ``profile.t0`` to the take-off, the posture is the squat of the same
    CoM drop (:func:`wbc.motion.ik.squat_posture`), the soles carry m (g + z̈) / 2 each,
    vertically through their centres, and the legs' own gravity is included (velocity terms are
    neglected). Returns a dict: ``peak_ratio`` the largest |τ| / τ_max over the leg joints, with
    its ``joint`` and time ``t`` [s]; ``peak_foot_force_N``; ``v_max`` [m/s] the take-off velocity
    of a push from the squat bottom in which every instant uses the largest vertical force the
    leg torques allow (bisection over the force, trapezoid rule over the height).
    """
    m, d = robot.model, robot.model.createData()
    mass = float(pin.computeTotalMass(m))
    feet = [robot.frame_id(robot.foot(s)) for s in SIDES]
    legs = leg_joints(robot)
    iv = np.array([robot.n_base + i for i in legs])
    tmax = robot.tau_max[legs]

    def lever(q):
        pin.computeJointJacobians(m, d, q)
        pin.framesForwardKinematics(m, d, q)
        gq = pin.computeGeneralizedGravity(m, d, q)[iv]
        a = sum(pin.getFrameJacobian(m, d, f, pin.ReferenceFrame.LOCAL)[2] for f in feet)[iv] / 2.0
        return gq, a  # τ_legs(F) = g − a F, F the total vertical force

    ts = np.linspace(profile.t0, profile.t_takeoff, n)
    best: dict[str, Any] = {"peak_ratio": 0.0, "joint": "", "t": 0.0, "peak_foot_force_N": 0.0}
    for t in ts:
        z, _, az = profile(t)
        F = mass * (g + az)
        gq, a = lever(squat_posture(robot, profile.z_stand - z))
        ratio = np.abs(gq - a * F) / tmax
        k = int(np.argmax(ratio))
        best["peak_foot_force_N"] = max(best["peak_foot_force_N"], float(F) / 2.0)
        if ratio[k] > best["peak_ratio"]:
            best.update(peak_ratio=float(ratio[k]), joint=robot.joint_names[legs[k]], t=float(t))
    zs = np.linspace(profile.z_stand - profile.squat_depth, profile.z_takeoff, n)
    acc: list[float] = []
    for z in zs:
        gq, a = lever(squat_posture(robot, profile.z_stand - z))
        lo, hi = 0.0, 20.0 * mass * g  # bisection on the total force within the torque limits
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.all(np.abs(gq - a * mid) <= tmax) else (lo, mid)
        acc.append(lo / mass - g)
    up = np.maximum(acc, 0.0)  # z̈ ≥ 0 at each height
    v2 = float(np.sum((up[1:] + up[:-1]) * np.diff(zs)))  # 2 ∫ z̈ dz by the trapezoid rule
    best["v_max"] = float(math.sqrt(max(v2, 0.0)))
    return best
