"""The built-in tasks' and contacts' terms in compiled code, written straight into the build.

A built-in task or contact declares what its terms are made of by
``compiled_terms(robot)`` (a :class:`~wbc.contacts.CompiledTerms`: a kind, the frame, row
indices and the arrays and scalars it reads); a task of a user's (the default method returns
None) keeps the Python protocol, and its ``terms(robot)`` join the same buffers as arrays.
:class:`.table.TermsTable` turns the declarations into one integer table of addresses (pinocchio's
data, the frame kernel's buffers, the tasks' own arrays, the layout's buffers) and one float
table (the scalars); :func:`step` reads them, writes every compiled row (J, f* − J̇v and the
weights of the tasks; Jc, J̇c v + stabilisation and each contact's centre and rotation; the
contact-force tasks' columns, weights and targets) and builds the eliminated QP by
:func:`.kernel.build_eliminated` in the same call. One call per step, with five array
arguments, whatever the number of tasks.

The formulas are those of ``wbc.tasks`` and ``wbc.contacts`` (their methods say which), on the
frame terms of ``wbc.frames``; the rotation and rigid-motion logarithms are pinocchio's
``log3``/``log6`` formulas (:func:`log3`, :func:`log6`). tests/test_qp_terms.py checks the
command against the Python path's (1e-10) on seeded states of talos and g1.

The tables are made and kept by :class:`.table.TermsTable`. After the solve, :func:`finish`
(or :func:`finish_at`, on a direct DAQP call's fixed buffers by address) expands x, τ and the
warm start.

numba's disk cache keys a kernel by its own file's content only: :func:`step` compiles
``kernel.build_eliminated`` into itself, so a change there (kernel.py) needs a change here too
(this line counts), or the cached :func:`step` keeps the former build (revision: the torque rows
written only where reduced; finish by Z's structure; H zeroed beside ε_a A; step's A, nle, fv by address;
the internal forces' null space by a QR where it is clearly of full rank; the task costs' upper
triangle, the tie-break and the LU reduction by loops; ``linalg_qr``'s norms by ``fro_norm``;
the LU's substitutions by ``lower_solve_inplace`` and ``unit_upper_solve_inplace``).
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import carray, njit, types
from numba.extending import intrinsic

from ...contacts import (
    TERM_COM,
    TERM_CONTACT,
    TERM_FORCE,
    TERM_FRAME,
    TERM_POSTURE,
)
from ...frames import _doubles_at, _int32s_at, _ints_at
from ...jit import warm
from ...solvers.daqp_backend import DaqpCall, _direct_functions
from . import kernel
from .config import ACTIVE_TOL

# the integer table: a header, the build's array records, then one record per task/contact
(_H_NTASK, _H_NCONT, _H_NFORCE, _H_NV, _H_NSLOT, _H_OUT, _H_OMF, _H_JCOM, _H_COM, _H_NFR, _H_NRED, _H_FV, _H_A,
 _H_NLE) = range(14)
_HEAD = 14  # _H_NRED: the inequality rows the build reduces (-1: all); then the addresses of the float
# table, and of the step's A (nv, nv) and nle (the frame kernel's buffer: robot.A, robot.nle)
_NB = 34  # arrays of build_eliminated, then the bounds DAQP reads; each (address, rows, cols)
_B0 = _HEAD  # first build record
_R0 = _B0 + 3 * _NB  # first task/contact record
_REC = 16  # ints per record: kind, row, dim, slot, fid, mode, nsel, flags, then 8 addresses
# build array indices (the order of build_eliminated's arguments)
(_A, _NLE, _JC, _DRIFT, _JT, _RT, _WT, _FIDX, _FW, _FREF, _GEO, _MBLK, _TAUMAX, _PRM, _IPRM, _N2, _MST,
 _C, _LO, _UP, _HH, _G, _K, _AEQ, _PERM, _Z, _X0, _HZ, _GZ, _CZ, _LZ, _UZ, _BL, _BU) = range(_NB)
_INT_ARRAYS = (_FIDX, _MBLK, _IPRM, _PERM)
_SE3 = 12
#: DAQP's infinity: infinite bounds become ±1e30 (as ``DaqpSolver`` passes them)
BIG = 1e30
_LOG_PI_MARGIN = 1e-2  # [rad] below π: the general log3 formula; above, the one near π
_WORK = 40  # doubles of scratch at the end of the float table
_LOG6_SERIES = 1e-2  # [rad] below it, log6's α, β by their series
_TAYLOR = 1e-4  # [rad] below it, θ / sin θ by its series (pinocchio's precision<3> for double)


@njit(cache=True, inline="always")
def log3(R, o):  # pragma: no cover - compiled
    """ω = log₃(R) (3,) of the column-major rotation ``R[o:o + 9]``: θ = acos((tr R − 1)/2),
    ω = θ / (2 sin θ) (R₂₁ − R₁₂, R₀₂ − R₂₀, R₁₀ − R₀₁) (its series below 1e-4 rad), and near
    π the axis from the diagonal, signed by the antisymmetric part."""
    r00, r10, r20 = R[o], R[o + 1], R[o + 2]
    r01, r11, r21 = R[o + 3], R[o + 4], R[o + 5]
    r02, r12, r22 = R[o + 6], R[o + 7], R[o + 8]
    tr = r00 + r11 + r22
    c = 0.5 * (tr - 1.0)
    if c > 1.0:
        c = 1.0
    elif c < -1.0:
        c = -1.0
    theta = math.acos(c)
    if theta < math.pi - _LOG_PI_MARGIN:
        if theta > _TAYLOR:
            t = theta / math.sin(theta)
        else:
            t = 1.0 + theta * theta / 6.0
        h = 0.5 * t
        return h * (r21 - r12), h * (r02 - r20), h * (r10 - r01)
    # near π: R ≈ 2 a aᵀ − I + sin θ [a]×, so a_i² = (R_ii − cos θ) / (1 − cos θ)
    s = 1.0 / (1.0 - c)
    a0 = math.sqrt(max(r00 - c, 0.0) * s)
    a1 = math.sqrt(max(r11 - c, 0.0) * s)
    a2 = math.sqrt(max(r22 - c, 0.0) * s)
    if r21 - r12 < 0.0:
        a0 = -a0
    if r02 - r20 < 0.0:
        a1 = -a1
    if r10 - r01 < 0.0:
        a2 = -a2
    return theta * a0, theta * a1, theta * a2


@njit(cache=True, inline="always")
def log6(R, o, p0, p1, p2):  # pragma: no cover - compiled
    """(v, ω) = log₆ of the rigid motion (R = ``R[o:o + 9]`` column-major, p): ω = log₃ R and
    v = α p − ½ ω × p + β (ω·p) ω with α = θ sin θ / (2 (1 − cos θ)),
    β = 1/θ² − sin θ / (2 θ (1 − cos θ)): pinocchio's formula, with 1 − cos θ as 2 sin²(θ/2)
    (no cancellation) and below 1e-2 rad the series 1 − θ²/12 − θ⁴/720, 1/12 + θ²/720 + θ⁴/30240
    (β's closed form cancels there)."""
    w0, w1, w2 = log3(R, o)
    t2 = w0 * w0 + w1 * w1 + w2 * w2
    t = math.sqrt(t2)
    if t < _LOG6_SERIES:
        alpha = 1.0 - t2 / 12.0 - t2 * t2 / 720.0
        beta = 1.0 / 12.0 + t2 / 720.0 + t2 * t2 / 30240.0
    else:
        st = math.sin(t)
        sh = math.sin(0.5 * t)
        inv = 1.0 / (4.0 * sh * sh)  # 1 / (2 (1 − cos θ))
        alpha = t * st * inv
        beta = 1.0 / t2 - st * inv / t
    c0, c1, c2 = w1 * p2 - w2 * p1, w2 * p0 - w0 * p2, w0 * p1 - w1 * p0
    d = beta * (w0 * p0 + w1 * p1 + w2 * p2)
    return (alpha * p0 - 0.5 * c0 + d * w0, alpha * p1 - 0.5 * c1 + d * w1, alpha * p2 - 0.5 * c2 + d * w2,
            w0, w1, w2)


@njit(cache=True)
def _vec(address, n):  # pragma: no cover - compiled
    return carray(_doubles_at(address), (n,))


@njit(cache=True)
def _ivec(address, n):  # pragma: no cover - compiled
    return carray(_ints_at(address), (n,))


@njit(cache=True)
def _a1(t, k):  # pragma: no cover - compiled
    """Build array ``k`` of the table as a vector (its record: address, length, 1)."""
    b = _B0 + 3 * k
    return carray(_doubles_at(t[b]), (t[b + 1],))


@njit(cache=True)
def _a2(t, k):  # pragma: no cover - compiled
    """Build array ``k`` of the table as a (rows, cols) C-ordered matrix."""
    b = _B0 + 3 * k
    return carray(_doubles_at(t[b]), (t[b + 1], t[b + 2]))


@njit(cache=True)
def _i1(t, k):  # pragma: no cover - compiled
    b = _B0 + 3 * k
    return carray(_ints_at(t[b]), (t[b + 1],))


@njit(cache=True)
def _i2(t, k):  # pragma: no cover - compiled
    b = _B0 + 3 * k
    return carray(_ints_at(t[b]), (t[b + 1], t[b + 2]))


@njit(cache=True)
def fill_terms(t, fv, q, v):  # pragma: no cover - compiled
    """Every compiled record's rows into the build's buffers (see the module docstring)."""
    nv, nslot = t[_H_NV], t[_H_NSLOT]
    out = _vec(t[_H_OUT], 3 + 6 * nslot + 6 * nv * nslot)  # com drift | drifts | Jacobians
    j0 = 3 + 6 * nslot
    oMf = _vec(t[_H_OMF], _SE3 * t[_H_NFR])
    Jcom = _vec(t[_H_JCOM], 3 * nv)  # column-major (3, nv)
    com = _vec(t[_H_COM], 3)
    Jt, rt, wt = _a2(t, _JT), _a1(t, _RT), _a1(t, _WT)
    Jc, cd, geo = _a2(t, _JC), _a1(t, _DRIFT), _a2(t, _GEO)  # geo: (n_c, 12) centre, rotation rows
    fidx, fw, fref = _i1(t, _FIDX), _a1(t, _FW), _a1(t, _FREF)
    n_rec = t[_H_NTASK] + t[_H_NCONT] + t[_H_NFORCE]
    wb = fv.ctypes.data + 8 * 4 * n_rec  # the scratch at the end of fv, as views (nothing is allocated)
    ev, Rt, e6, vr, ar = _vec(wb, 6), _vec(wb + 48, 9), _vec(wb + 120, 6), _vec(wb + 168, 6), _vec(wb + 216, 6)
    for k in range(n_rec):
        r = _R0 + _REC * k
        kind, row, dim, slot, fid, mode, nsel, flags = (t[r], t[r + 1], t[r + 2], t[r + 3], t[r + 4], t[r + 5],
                                                        t[r + 6], t[r + 7])
        a = r + 8
        if kind == TERM_COM:  # ComTask: J = Jcom[sel], J̇v = com drift[sel], e = (c_ref − c)[sel]
            sel = _ivec(t[a], dim)
            ref_pos, ref_vel = _vec(t[a + 1], 3), _vec(t[a + 2], 3)
            ref_acc, kp, kd, w = _vec(t[a + 3], dim), _vec(t[a + 4], dim), _vec(t[a + 5], dim), _vec(t[a + 6], dim)
            for i in range(dim):
                s = sel[i]
                jv = 0.0
                for j in range(nv):
                    x = Jcom[3 * j + s]
                    Jt[row + i, j] = x
                    jv += x * v[j]
                e = ref_pos[s] - com[s]
                de = ref_vel[s] - jv
                fs = (kd[i] * de + ref_acc[i]) + kp[i] * e  # Task.desired_acceleration's order
                rt[row + i] = fs - out[s]
                wt[row + i] = w[i]
        elif kind == TERM_POSTURE:  # PostureTask: J = S[joints], J̇v = 0, e = q_ref − q[joints]
            iq, iv = _ivec(t[a], dim), _ivec(t[a + 1], dim)
            ref_pos, ref_vel = _vec(t[a + 2], dim), _vec(t[a + 3], dim)
            ref_acc, kp, kd, w = _vec(t[a + 4], dim), _vec(t[a + 5], dim), _vec(t[a + 6], dim), _vec(t[a + 7], dim)
            for i in range(dim):
                for j in range(nv):
                    Jt[row + i, j] = 0.0
                Jt[row + i, iv[i]] = 1.0
                e = ref_pos[i] - q[iq[i]]
                de = ref_vel[i] - v[iv[i]]
                rt[row + i] = (kd[i] * de + ref_acc[i]) + kp[i] * e
                wt[row + i] = w[i]
        elif kind == TERM_FRAME:  # FrameTask, world-aligned: J = J_LWA[rows], e (FrameTask._errors)
            rows, esel = _ivec(t[a], dim), _ivec(t[a + 1], dim)
            ref = _vec(t[a + 2], _SE3)  # the reference placement: R (column-major), p
            twist, ref_acc = _vec(t[a + 3], 6), _vec(t[a + 4], dim)
            kp, kd, w = _vec(t[a + 5], dim), _vec(t[a + 6], dim), _vec(t[a + 7], dim)
            J6 = j0 + 6 * nv * slot
            d6 = 3 + 6 * slot
            oo = _SE3 * fid
            # e: [position; orientation] errors (the mode's half only)
            if mode != 2:  # position (pose: the first half)
                for i in range(3):
                    ev[i] = ref[9 + i] - oMf[oo + 9 + i]
            if mode != 1:  # orientation: R log₃(Rᵀ R_ref)
                # Rt = Rᵀ R_ref, column-major
                for c in range(3):
                    for i in range(3):
                        Rt[3 * c + i] = (oMf[oo + 3 * i] * ref[3 * c] + oMf[oo + 3 * i + 1] * ref[3 * c + 1]
                                         + oMf[oo + 3 * i + 2] * ref[3 * c + 2])
                w0, w1, w2 = log3(Rt, 0)
                h = 0 if mode == 2 else 3
                for i in range(3):
                    ev[h + i] = oMf[oo + i] * w0 + oMf[oo + 3 + i] * w1 + oMf[oo + 6 + i] * w2
            for i in range(dim):
                s = rows[i]
                jv = 0.0
                for j in range(nv):
                    x = out[J6 + s * nv + j]
                    Jt[row + i, j] = x
                    jv += x * v[j]
                de = twist[s] - jv
                fs = (kp[i] * ev[esel[i]] + kd[i] * de) + ref_acc[i]  # FrameTask.terms' order
                rt[row + i] = fs - out[d6 + s]
                wt[row + i] = w[i]
        elif kind == TERM_CONTACT:  # Contact.terms: LOCAL rows, drift + stabilisation
            sel = _ivec(t[a], dim)
            J6 = j0 + 6 * nv * slot
            d6 = 3 + 6 * slot
            oo = _SE3 * fid
            ckp, ckd = fv[4 * k], fv[4 * k + 1]
            stab = (flags & 1) != 0
            e6[:] = 0.0
            if stab and (flags & 2) != 0 and ckp > 0:  # log₆(oMc_ref⁻¹ oMc) kp
                ref = _vec(t[a + 1], _SE3)
                # oMc_ref⁻¹ oMc = (R_refᵀ R, R_refᵀ (p − p_ref))
                for c in range(3):
                    for i in range(3):
                        Rt[3 * c + i] = (ref[3 * i] * oMf[oo + 3 * c] + ref[3 * i + 1] * oMf[oo + 3 * c + 1]
                                         + ref[3 * i + 2] * oMf[oo + 3 * c + 2])
                dp0, dp1, dp2 = oMf[oo + 9] - ref[9], oMf[oo + 10] - ref[10], oMf[oo + 11] - ref[11]
                p0 = ref[0] * dp0 + ref[1] * dp1 + ref[2] * dp2
                p1 = ref[3] * dp0 + ref[4] * dp1 + ref[5] * dp2
                p2 = ref[6] * dp0 + ref[7] * dp1 + ref[8] * dp2
                l6 = log6(Rt, 0, p0, p1, p2)
                for i in range(6):
                    e6[i] = l6[i] * ckp
            vr[:] = 0.0  # the reference twist and acceleration in the contact's axes
            ar[:] = 0.0
            if (flags & 4) != 0:
                xr = _vec(t[a + 2], 6)
                for h in range(2):
                    for i in range(3):
                        vr[3 * h + i] = (oMf[oo + 3 * i] * xr[3 * h] + oMf[oo + 3 * i + 1] * xr[3 * h + 1]
                                         + oMf[oo + 3 * i + 2] * xr[3 * h + 2])
            if (flags & 8) != 0:
                xa = _vec(t[a + 3], 6)
                for h in range(2):
                    for i in range(3):
                        ar[3 * h + i] = (oMf[oo + 3 * i] * xa[3 * h] + oMf[oo + 3 * i + 1] * xa[3 * h + 1]
                                         + oMf[oo + 3 * i + 2] * xa[3 * h + 2])
            for i in range(dim):
                s = sel[i]
                jv = 0.0
                for j in range(nv):
                    x = out[J6 + s * nv + j]
                    Jc[row + i, j] = x
                    jv += x * v[j]
                dr = out[d6 + s]
                if stab:
                    dr += (e6[s] - ar[s]) + ckd * (jv - vr[s])
                cd[row + i] = dr
            ci = mode  # the contact's index in the set (its geo row)
            for i in range(3):
                geo[ci, i] = oMf[oo + 9 + i]  # the centre, then the rotation's rows
                for j in range(3):
                    geo[ci, 3 + 3 * i + j] = oMf[oo + 3 * j + i]
        elif kind == TERM_FORCE:  # ContactForceTask: its components' columns of x, weights, targets
            comp = _ivec(t[a], dim)
            w, wrench = _vec(t[a + 1], dim), _vec(t[a + 2], nsel)
            for i in range(dim):
                fidx[row + i] = fid + comp[i]
                fw[row + i] = w[i]
                fref[row + i] = wrench[comp[i]]


@njit(cache=True)
def step(table_at, q, v):  # pragma: no cover - compiled
    """One step's compiled terms and the eliminated QP (:func:`.kernel.build_eliminated`);
    its status. ``table_at``: the integer table's address (its header holds those of the float
    table, 4 per record, and of the step's rigid-body terms A and nle); q, v the state."""
    h = _ivec(table_at, _HEAD)
    n_rec = h[_H_NTASK] + h[_H_NCONT] + h[_H_NFORCE]
    t = _ivec(table_at, _R0 + _REC * n_rec)
    nv = t[_H_NV]
    fill_terms(t, _vec(t[_H_FV], 4 * n_rec + _WORK), q, v)
    A_rb, nle = carray(_doubles_at(t[_H_A]), (nv, nv)), _vec(t[_H_NLE], nv)
    b = _B0 + 3 * _GEO
    geo = carray(_doubles_at(t[b]), (t[b + 1], 4, 3))
    lz, uz = _a1(t, _LZ), _a1(t, _UZ)
    status = kernel.build_eliminated(
        A_rb, nle, _a2(t, _JC), _a1(t, _DRIFT), _a2(t, _JT), _a1(t, _RT), _a1(t, _WT), _i1(t, _FIDX),
        _a1(t, _FW), _a1(t, _FREF), geo, _i2(t, _MBLK), _a1(t, _TAUMAX), _a1(t, _PRM), _i1(t, _IPRM),
        _a2(t, _N2), _a2(t, _MST), _a2(t, _C), _a1(t, _LO), _a1(t, _UP), _a2(t, _HH), _a1(t, _G), _a2(t, _K),
        _a2(t, _AEQ), _i1(t, _PERM), _a2(t, _Z), _a1(t, _X0), _a2(t, _HZ), _a1(t, _GZ), _a2(t, _CZ), lz, uz,
        t[_H_NRED])
    _daqp_bounds(t, 0, lz.shape[0] if t[_H_NRED] < 0 else t[_H_NRED])
    return status


@njit(cache=True)
def _daqp_bounds(t, r0, r1):  # pragma: no cover - compiled
    """Rows r0:r1 of the bounds as DAQP takes them (finite: ±BIG for none)."""
    lz, uz, bl, bu = _a1(t, _LZ), _a1(t, _UZ), _a1(t, _BL), _a1(t, _BU)
    for i in range(r0, r1):
        bl[i] = max(lz[i], -BIG)
        bu[i] = min(uz[i], BIG)


@njit(cache=True)
def complete(table_at, r0, r1):  # pragma: no cover - compiled
    """Reduce rows r0:r1 of the inequalities, which :func:`step` left out (``_H_NRED``), and
    their DAQP bounds (:func:`.kernel.reduce_rows`)."""
    h = _ivec(table_at, _HEAD)
    t = _ivec(table_at, _R0 + _REC * (h[_H_NTASK] + h[_H_NCONT] + h[_H_NFORCE]))
    iprm = _i1(t, _IPRM)
    if iprm[2] and r1 > iprm[1]:  # the torque rows, which step leaves unwritten with the rows it leaves out
        kernel.torque_rows(_a2(t, _C), _a2(t, _K), iprm[1])
    kernel.reduce_rows(_a2(t, _C), _a1(t, _LO), _a1(t, _UP), _a2(t, _Z), _a1(t, _X0), _a2(t, _CZ), _a1(t, _LZ),
                       _a1(t, _UZ), r0, r1)
    _daqp_bounds(t, r0, r1)


@njit(cache=True)
def finish(table_at, z, lam, nle, x, tau, sense):  # pragma: no cover - compiled
    """After DAQP: x = x₀ + Z z, τ = K x + nle_u, DAQP's warm start (``sense``, one flag per
    row solved: 1 upper bound active, 3 lower, from the multipliers ``lam``); returns
    max_i |τ_i| / τ_max,i (> 1: a torque limit is violated; the caller re-solves with the
    torque rows where it left them out), NaN if x or τ is not finite (a NaN in the problem
    that the solve passed through: the caller takes the general way, which reports it)."""
    h = _ivec(table_at, _HEAD)
    t = _ivec(table_at, _R0 + _REC * (h[_H_NTASK] + h[_H_NCONT] + h[_H_NFORCE]))
    return _finish(t, z, lam, nle, x, tau, sense)


@njit(cache=True)
def finish_at(table_at, solved_at, nle, n_active):  # pragma: no cover - compiled
    """:func:`finish` on the arrays whose addresses the integer table at ``solved_at`` holds
    (z, λ, x, τ, sense (C ints), then the counts of λ and sense: a raw solve's fixed buffers,
    no array to unbox), and the rows among the first ``n_active`` whose multiplier exceeds
    ``ACTIVE_TOL`` (:func:`count_active`): (ratio, active rows)."""
    h = _ivec(table_at, _HEAD)
    t = _ivec(table_at, _R0 + _REC * (h[_H_NTASK] + h[_H_NCONT] + h[_H_NFORCE]))
    s = _ivec(solved_at, 6)
    b = _B0 + 3 * _Z
    n, k = t[b + 1], t[b + 2]
    m = s[5]
    z, lam = _vec(s[0], k), _vec(s[1], m)
    x, tau = _vec(s[2], n), _vec(s[3], t[_B0 + 3 * _K + 1])
    sense = carray(_int32s_at(s[4]), (m,))
    ratio = _finish(t, z, lam, nle, x, tau, sense)
    return ratio, count_active(lam, n_active, ACTIVE_TOL)


@njit(cache=True)
def _finish(t, z, lam, nle, x, tau, sense):  # pragma: no cover - compiled
    """:func:`finish` on the integer table ``t``."""
    Z, x0, K, tau_max = _a2(t, _Z), _a1(t, _X0), _a2(t, _K), _a1(t, _TAUMAX)
    perm = _i1(t, _PERM)  # the basic variables perm[:ne], the free ones perm[ne:]
    nb = _i1(t, _IPRM)[0]
    n, k = Z.shape
    ne = n - k
    finite = True
    for c in range(k):  # a free variable's row of Z is the unit row e_c: x = x₀ + z_c
        i = perm[ne + c]
        s = x0[i] + z[c]
        x[i] = s
        finite &= abs(s) < np.inf  # False for a NaN too
    for r in range(ne):  # a basic variable's: x = x₀ + Z[i] z
        i = perm[r]
        s = x0[i]
        for j in range(k):
            s += Z[i, j] * z[j]
        x[i] = s
        finite &= abs(s) < np.inf
    worst = 0.0
    for i in range(K.shape[0]):
        s = 0.0
        for j in range(n):
            s += K[i, j] * x[j]
        s += nle[nb + i]
        tau[i] = s
        a = abs(s)
        finite &= a < np.inf
        if a > 0.0:
            r = a / tau_max[i] if tau_max[i] > 0.0 else np.inf
            worst = max(worst, r)
    for i in range(sense.shape[0]):
        sense[i] = 1 if lam[i] > 0.0 else (3 if lam[i] < 0.0 else 0)
    return worst if finite else np.nan


@intrinsic
def _call3(typingctx, fn, a, b, c):  # pragma: no cover - compiled
    """Call the C function ``void f(void*, void*, void*)`` at address ``fn`` with three addresses."""
    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        f = builder.inttoptr(args[0], ir.FunctionType(ir.VoidType(), [ptr, ptr, ptr]).as_pointer())
        builder.call(f, [builder.inttoptr(x, ptr) for x in args[1:]])
        return context.get_dummy_value()

    return types.void(types.int64, types.int64, types.int64, types.int64), codegen


@njit(cache=True)
def solve_finish(daqp_at, table_at, solved_at, nle, n_active):  # pragma: no cover - compiled
    """One direct DAQP solve (``DaqpCall.at``: ``daqp_quadprog`` and its three structs' addresses,
    the same C call as ``DaqpCall()``), then, where it solved (exit flag 1 or 2), :func:`finish_at`:
    (exit flag, iterations, the torques' largest ratio to their limits, active rows); the ratio NaN
    and no active row where it did not solve."""
    call = _ivec(daqp_at, 4)
    _call3(call[0], call[1], call[2], call[3])
    res = carray(_int32s_at(call[1]), (10,))  # DAQPResult: the exit flag and iterations at int32 8, 9
    flag, iterations = res[8], res[9]
    if flag == 1 or flag == 2:
        ratio, active = finish_at(table_at, solved_at, nle, n_active)
        return flag, iterations, ratio, active
    return flag, iterations, np.nan, 0


@njit(cache=True)
def count_active(lam, n, tol):  # pragma: no cover - compiled
    """The rows among the first ``n`` of ``lam`` whose multiplier exceeds ``tol`` in size."""
    c = 0
    for i in range(min(n, lam.shape[0])):
        if abs(lam[i]) > tol:
            c += 1
    return c


def warm_up() -> None:
    """Compile (or load from numba's cache) the QP's kernels (:func:`.kernel.warm_up`) and
    :func:`step`, :func:`finish`, :func:`complete` for the types the controller passes, outside
    any control loop (a cold start says so on the console: ``wbc.jit``)."""
    global _warm
    if _warm:
        return
    from ...solvers.elimination import lu_reduce

    compiled = (kernel.build_eliminated, kernel.assemble_equalities, kernel.torque_map, kernel.torque_rows,
                kernel.torque_bounds, kernel.two_soles, kernel.internal_forces, kernel.reduce_rows, lu_reduce, step,
                finish, finish_at, solve_finish, complete, count_active)
    warm("the QP controller", _warm_up, compiled)
    _warm = True


def _warm_up() -> None:
    from .table import _address, _point_build

    kernel.warm_up()
    nv, m, n_in = 7, 6, 3
    n, ne = nv + m, 6 + m
    k = n - ne
    f = np.zeros
    rng = np.random.default_rng(0)
    build = {_JC: rng.standard_normal((m, nv)), _DRIFT: f(m), _JT: f((1, nv)), _RT: f(1), _WT: f(1),
             _FIDX: f(0, dtype=np.int64), _FW: f(0), _FREF: f(0), _GEO: f((1, 12)), _MBLK: f((1, 4), dtype=np.int64),
             _TAUMAX: f(1), _PRM: np.array([1e-7, 1.0, 0.0, 0.0, 1e-10]),
             _IPRM: np.array([6, 0, 0, 0, 0, 0, 0], dtype=np.int64), _N2: f((m, 2)), _MST: f((6, m)),
             _C: f((n_in, n)), _LO: f(n_in), _UP: f(n_in), _HH: f((n, n)), _G: f(n), _K: f((1, n)), _AEQ: f((ne, n)),
             _PERM: f(n, dtype=np.int64), _Z: f((n, k)), _X0: f(n), _HZ: f((k, k)), _GZ: f(k), _CZ: f((n_in, k)),
             _LZ: f(n_in), _UZ: f(n_in), _BL: f(n_in), _BU: f(n_in)}
    t = np.zeros(_R0, dtype=np.int64)
    t[_H_NV], t[_H_NRED] = nv, -1
    _point_build(t, build)
    fv, A_rb, nle = f(_WORK), np.eye(nv), f(nv)
    t[_H_FV], t[_H_A], t[_H_NLE] = _address(fv), _address(A_rb), _address(nle)
    step(_address(t), f(nv + 1), f(nv))
    finish(_address(t), f(k), f(n_in), f(nv), f(n), f(1), np.zeros(n_in, dtype=np.intc))
    complete(_address(t), 0, n_in)
    count_active(f(n_in), n_in, 1e-9)
    bufs = (f(k), f(n_in), f(n), f(1), np.zeros(n_in, dtype=np.intc))
    solved = np.array([_address(a) for a in bufs[:4]] + [int(bufs[4].__array_interface__["data"][0]), n_in],
                      dtype=np.int64)
    finish_at(_address(t), _address(solved), f(nv), n_in)
    fns = _direct_functions()
    if fns is not None:  # the direct DAQP call and the expansion, on a problem of one variable
        sense = np.zeros(n_in, dtype=np.intc)
        call = DaqpCall(fns, {}, np.eye(k), f(k), f((n_in, k)), np.ones(n_in), -np.ones(n_in), sense)
        solved = np.array([_address(call.x), _address(call.lam), _address(bufs[2]), _address(bufs[3]),
                           int(sense.__array_interface__["data"][0]), n_in], dtype=np.int64)
        solve_finish(_address(call.at), _address(t), _address(solved), f(nv), n_in)


_warm = False
