"""Frame terms composed in compiled code (numba) from what one ``computeAllTerms`` leaves.

After ``pin.computeAllTerms(model, data, q, v)``, pinocchio's ``data`` holds, per joint i, the
placement oMi, the spatial velocity v_i and the q̈ = 0 bias acceleration a_i (both in the
joint's LOCAL frame), and every joint's WORLD Jacobian in ``data.J`` (6, nv). A frame f on
joint i with fixed placement iMf in it (``model.frames[f].placement``) then has, with
oMf = oMi · iMf = (R, p):

- WORLD Jacobian: the columns of ``data.J`` of joint i's support (the other columns zero);
- LOCAL_WORLD_ALIGNED Jacobian: the same columns moved to the frame origin,
  linear −= p × angular;
- LOCAL Jacobian: those rotated into the frame's axes, Rᵀ (each half);
- classical drift (the frame's acceleration at q̈ = 0): the spatial bias acceleration a_i
  and velocity v_i expressed in ``ref`` (iMf⁻¹ for LOCAL; R_oi with the lever iMf's origin
  for LOCAL_WORLD_ALIGNED; oMi for WORLD), then linear += angular velocity × linear velocity.

These are pinocchio's own formulas (``getFrameJacobian``, ``getFrameClassicalAcceleration``),
in the same order of operations; tests/test_frames.py checks them against those functions.

The CoM drift J̇com v: for a floating base from the free-flyer rows of nle (the whole robot's
momentum rate at q̈ = 0 plus its weight, in the base frame): c̈ = R_base nle[:3] / m + g; for a
fixed base as the mass-weighted sum of the bodies' CoM classical accelerations at q̈ = 0.

The kernel reads pinocchio's memory in place. ``data.oMi``, ``data.v``, ``data.a`` and
``data.oMf`` are contiguous arrays of SE3 (a 3×3 column-major rotation, then the translation:
12 doubles) and Motion (linear, angular: 6 doubles) that live as long as ``data``; ``data.J``
is (6, nv) column-major; :class:`FrameKernel` checks this layout once, from the addresses of
pinocchio's zero-copy views, and refuses a ``data`` that does not have it. One call per step
takes three integers, the addresses of an integer table (holding those addresses and the
frame records), a float table (the constant placements and body inertias) and the output
buffer: a binding call costs 0.2-1 µs and numba unboxes each array argument (~0.1 µs, and
a small allocation), so the step makes one call, with no array to unbox, and allocates
nothing.

Frames are registered as they are first asked for (frame id and reference frame); the kernel
composes exactly the registered ones, writes each registered frame's oMf into ``data.oMf``
(so ``data.oMf[f]`` holds for a registered frame as after ``updateFramePlacements``) and its
Jacobians and drifts into preallocated slots, and copies the model terms (the mass matrix made
symmetric, nle, g, b = nle − g, Jcom, com) beside them. The arrays returned are views of the
output buffer, overwritten at the next update.

Models with mimic joints (``nvExtended != nv``) are refused: their Jacobian columns are sums.
The first call compiles (a few seconds, then cached on disk by numba beside this module);
:class:`FrameKernel` makes it at construction, never in a control loop.
"""

from __future__ import annotations

import ctypes

import numpy as np
import pinocchio as pin
from numba import carray, njit, types
from numba.extending import intrinsic

from .errors import ModelError
from .jit import warm

#: reference frames, as pinocchio's enum values (WORLD 0, LOCAL 1, LOCAL_WORLD_ALIGNED 2)
WORLD, LOCAL, LOCAL_WORLD_ALIGNED = int(pin.WORLD), int(pin.LOCAL), int(pin.LOCAL_WORLD_ALIGNED)
#: CoM drift modes
COM_FLOATING, COM_FIXED = 1, 2

# integer table: header, then one record per registered frame, then the support columns
# nf, nv, njoints, nframes, com mode, &J, &oMi, &v, &a, &oMf, &nle, nslot, table length, &M, &g, &Jcom, &com
_HEAD = 17
_REC = 8  # fid, joint, slot[WORLD], slot[LOCAL], slot[LWA], first column (in the table), ncols, -
_SE3, _MOTION = 12, 6  # doubles per pinocchio SE3 and Motion


@intrinsic
def _doubles_at(typingctx, address):  # pragma: no cover - compiled
    """A ``float64*`` from an integer address (to view pinocchio's memory with ``carray``)."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return types.CPointer(types.float64)(types.int64), codegen


@njit(cache=True, inline="always")
def _cross(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    """a × b, as Eigen's ``cross`` orders it."""
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True, inline="always")
def _rot(R, o, x0, x1, x2):  # pragma: no cover - compiled
    """R x for the column-major 3×3 R = ``R[o:o + 9]``."""
    return (R[o] * x0 + R[o + 3] * x1 + R[o + 6] * x2,
            R[o + 1] * x0 + R[o + 4] * x1 + R[o + 7] * x2,
            R[o + 2] * x0 + (R[o + 5] * x1 + R[o + 8] * x2))


@njit(cache=True, inline="always")
def _rot_t(R, o, x0, x1, x2):  # pragma: no cover - compiled
    """Rᵀ x for the column-major 3×3 R = ``R[o:o + 9]``."""
    return (R[o] * x0 + R[o + 1] * x1 + R[o + 2] * x2,
            R[o + 3] * x0 + R[o + 4] * x1 + R[o + 5] * x2,
            R[o + 6] * x0 + R[o + 7] * x1 + R[o + 8] * x2)


@intrinsic
def _ints_at(typingctx, address):  # pragma: no cover - compiled
    """An ``int64*`` from an integer address."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return types.CPointer(types.int64)(types.int64), codegen


@intrinsic
def _int32s_at(typingctx, address):  # pragma: no cover - compiled
    """An ``int32*`` (C int) from an integer address."""
    def codegen(context, builder, signature, args):
        return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

    return types.CPointer(types.int32)(types.int64), codegen


@njit(cache=True)
def compose(iprm_at, fprm_at, out_at):  # pragma: no cover - compiled
    """Every registered frame's oMf (into ``data.oMf``), Jacobians and drifts, the CoM drift,
    and copies of the model terms, from pinocchio's data after ``computeAllTerms``. The
    arguments are the addresses of the integer table, the float table and the output buffer
    (integers: no array to unbox, nothing allocated); see the module docstring and
    :meth:`FrameKernel._rebuild` for the tables; out = [com drift (3) | drifts (nslot, 6) |
    Jacobians (nslot, 6, nv) | A (nv, nv) | nle (nv) | g (nv) | b (nv) | Jcom (3, nv) | com (3)].
    Returns whether every joint's placement and velocity is finite (each value of q enters its
    joint's placement, each of v its joint's velocity: a NaN or an infinity in q or v shows
    there)."""
    _model_terms(iprm_at, out_at)
    head = carray(_ints_at(iprm_at), (_HEAD,))
    nf, nv, nj, nfr, com_mode, nslot = head[0], head[1], head[2], head[3], head[4], head[11]
    iprm = carray(_ints_at(iprm_at), (head[12],))
    fprm = carray(_doubles_at(fprm_at), (4 + 4 * nj + _SE3 * nf,))
    out = carray(_doubles_at(out_at), (3 + 6 * nslot + 6 * nv * nslot + nv * nv + 3 * nv + 3 * nv + 3,))
    Jw = carray(_doubles_at(iprm[5]), (nv * 6,))  # column j of data.J at 6 j
    oMi = carray(_doubles_at(iprm[6]), (nj * _SE3,))
    vel = carray(_doubles_at(iprm[7]), (nj * _MOTION,))
    acc = carray(_doubles_at(iprm[8]), (nj * _MOTION,))
    oMf = carray(_doubles_at(iprm[9]), (nfr * _SE3,))
    nle = carray(_doubles_at(iprm[10]), (nv,))
    finite = True
    for x in oMi:
        finite &= abs(x) < np.inf  # False for a NaN too
    for x in vel:
        finite &= abs(x) < np.inf
    d0 = 3
    j0 = 3 + 6 * nslot
    fb = 4 + 4 * nj  # the frames' placements iMf in fprm
    for k in range(nf):
        r = _HEAD + _REC * k
        fid, i = iprm[r], iprm[r + 1]
        s_w, s_l, s_a = iprm[r + 2 + 0], iprm[r + 2 + 1], iprm[r + 2 + 2]
        fo = fb + _SE3 * k  # iMf: rotation fprm[fo:fo+9], translation fprm[fo+9:fo+12]
        io = _SE3 * i
        oo = _SE3 * fid
        # oMf = oMi · iMf: R = R_oi R_if, p = p_oi + R_oi p_if
        for c in range(3):
            x0, x1, x2 = _rot(oMi, io, fprm[fo + 3 * c], fprm[fo + 3 * c + 1], fprm[fo + 3 * c + 2])
            oMf[oo + 3 * c], oMf[oo + 3 * c + 1], oMf[oo + 3 * c + 2] = x0, x1, x2
        x0, x1, x2 = _rot(oMi, io, fprm[fo + 9], fprm[fo + 10], fprm[fo + 11])
        px, py, pz = oMi[io + 9] + x0, oMi[io + 10] + x1, oMi[io + 11] + x2
        oMf[oo + 9], oMf[oo + 10], oMf[oo + 11] = px, py, pz
        # Jacobians: the support columns of data.J, moved to the frame
        for n in range(iprm[r + 6]):
            j = iprm[iprm[r + 5] + n]
            w = 6 * j
            l0, l1, l2 = Jw[w], Jw[w + 1], Jw[w + 2]
            a0, a1, a2 = Jw[w + 3], Jw[w + 4], Jw[w + 5]
            if s_w >= 0:
                o = j0 + 6 * nv * s_w + j
                out[o], out[o + nv], out[o + 2 * nv] = l0, l1, l2
                out[o + 3 * nv], out[o + 4 * nv], out[o + 5 * nv] = a0, a1, a2
            c0, c1, c2 = _cross(px, py, pz, a0, a1, a2)
            l0, l1, l2 = l0 - c0, l1 - c1, l2 - c2  # linear velocity at the frame origin
            if s_a >= 0:
                o = j0 + 6 * nv * s_a + j
                out[o], out[o + nv], out[o + 2 * nv] = l0, l1, l2
                out[o + 3 * nv], out[o + 4 * nv], out[o + 5 * nv] = a0, a1, a2
            if s_l >= 0:
                o = j0 + 6 * nv * s_l + j
                out[o], out[o + nv], out[o + 2 * nv] = _rot_t(oMf, oo, l0, l1, l2)
                out[o + 3 * nv], out[o + 4 * nv], out[o + 5 * nv] = _rot_t(oMf, oo, a0, a1, a2)
        # classical drifts: the frame's velocity and bias acceleration in ref, then
        # linear += angular velocity × linear velocity
        mo = _MOTION * i
        vl0, vl1, vl2, va0, va1, va2 = vel[mo], vel[mo + 1], vel[mo + 2], vel[mo + 3], vel[mo + 4], vel[mo + 5]
        al0, al1, al2, aa0, aa1, aa2 = acc[mo], acc[mo + 1], acc[mo + 2], acc[mo + 3], acc[mo + 4], acc[mo + 5]
        if s_l >= 0:  # iMf⁻¹ applied to v_i and a_i: Rᵀ (linear − p × angular), Rᵀ angular
            f0, f1, f2 = fprm[fo + 9], fprm[fo + 10], fprm[fo + 11]
            c0, c1, c2 = _cross(f0, f1, f2, va0, va1, va2)
            wl0, wl1, wl2 = _rot_t(fprm, fo, vl0 - c0, vl1 - c1, vl2 - c2)
            wa0, wa1, wa2 = _rot_t(fprm, fo, va0, va1, va2)
            c0, c1, c2 = _cross(f0, f1, f2, aa0, aa1, aa2)
            bl0, bl1, bl2 = _rot_t(fprm, fo, al0 - c0, al1 - c1, al2 - c2)
            o = d0 + 6 * s_l
            c0, c1, c2 = _cross(wa0, wa1, wa2, wl0, wl1, wl2)
            out[o], out[o + 1], out[o + 2] = bl0 + c0, bl1 + c1, bl2 + c2
            out[o + 3], out[o + 4], out[o + 5] = _rot_t(fprm, fo, aa0, aa1, aa2)
        if s_a >= 0:  # R_oi (linear + angular × p_if), R_oi angular
            f0, f1, f2 = fprm[fo + 9], fprm[fo + 10], fprm[fo + 11]
            c0, c1, c2 = _cross(va0, va1, va2, f0, f1, f2)
            wl0, wl1, wl2 = _rot(oMi, io, vl0 + c0, vl1 + c1, vl2 + c2)
            wa0, wa1, wa2 = _rot(oMi, io, va0, va1, va2)
            c0, c1, c2 = _cross(aa0, aa1, aa2, f0, f1, f2)
            bl0, bl1, bl2 = _rot(oMi, io, al0 + c0, al1 + c1, al2 + c2)
            o = d0 + 6 * s_a
            c0, c1, c2 = _cross(wa0, wa1, wa2, wl0, wl1, wl2)
            out[o], out[o + 1], out[o + 2] = bl0 + c0, bl1 + c1, bl2 + c2
            out[o + 3], out[o + 4], out[o + 5] = _rot(oMi, io, aa0, aa1, aa2)
        if s_w >= 0:  # oMi applied: R linear + p_oi × (R angular), R angular
            q0, q1, q2 = oMi[io + 9], oMi[io + 10], oMi[io + 11]
            wa0, wa1, wa2 = _rot(oMi, io, va0, va1, va2)
            x0, x1, x2 = _rot(oMi, io, vl0, vl1, vl2)
            c0, c1, c2 = _cross(q0, q1, q2, wa0, wa1, wa2)
            wl0, wl1, wl2 = x0 + c0, x1 + c1, x2 + c2
            ba0, ba1, ba2 = _rot(oMi, io, aa0, aa1, aa2)
            x0, x1, x2 = _rot(oMi, io, al0, al1, al2)
            c0, c1, c2 = _cross(q0, q1, q2, ba0, ba1, ba2)
            o = d0 + 6 * s_w
            e0, e1, e2 = _cross(wa0, wa1, wa2, wl0, wl1, wl2)
            out[o], out[o + 1], out[o + 2] = (x0 + c0) + e0, (x1 + c1) + e1, (x2 + c2) + e2
            out[o + 3], out[o + 4], out[o + 5] = ba0, ba1, ba2
    # the CoM drift J̇com v
    inv_m = fprm[0]
    if com_mode == COM_FLOATING:  # c̈ = R_base nle[:3] / m + g, each row summed left to right
        R, n0, n1, n2 = _SE3, nle[0], nle[1], nle[2]  # (as RobotModel's default path does)
        x0 = oMi[R] * n0 + oMi[R + 3] * n1 + oMi[R + 6] * n2
        x1 = oMi[R + 1] * n0 + oMi[R + 4] * n1 + oMi[R + 7] * n2
        x2 = oMi[R + 2] * n0 + oMi[R + 5] * n1 + oMi[R + 8] * n2
        out[0], out[1], out[2] = x0 * inv_m + fprm[1], x1 * inv_m + fprm[2], x2 * inv_m + fprm[3]
    elif com_mode == COM_FIXED:  # Σ m_i R_oi (a_i + α_i × c_i + ω_i × (v_i + ω_i × c_i)) / m
        s0, s1, s2 = 0.0, 0.0, 0.0
        for i in range(1, nj):
            b = 4 + 4 * i
            mi, k0, k1, k2 = fprm[b], fprm[b + 1], fprm[b + 2], fprm[b + 3]
            mo = _MOTION * i
            c0, c1, c2 = _cross(vel[mo + 3], vel[mo + 4], vel[mo + 5], k0, k1, k2)
            u0, u1, u2 = vel[mo] + c0, vel[mo + 1] + c1, vel[mo + 2] + c2  # velocity of the body CoM
            c0, c1, c2 = _cross(acc[mo + 3], acc[mo + 4], acc[mo + 5], k0, k1, k2)
            e0, e1, e2 = _cross(vel[mo + 3], vel[mo + 4], vel[mo + 5], u0, u1, u2)
            x0, x1, x2 = _rot(oMi, _SE3 * i, acc[mo] + c0 + e0, acc[mo + 1] + c1 + e1, acc[mo + 2] + c2 + e2)
            s0 += mi * x0
            s1 += mi * x1
            s2 += mi * x2
        out[0], out[1], out[2] = s0 * inv_m, s1 * inv_m, s2 * inv_m
    return finite


@njit(cache=True)
def _model_terms(iprm_at, out_at):  # pragma: no cover - compiled
    """The copies of computeAllTerms' results into the output buffer (after the frame terms):
    A = data.M with its strict lower triangle taken from the upper one (computeAllTerms leaves
    scratch values there), nle, g, b = nle − g, Jcom (row-major here, column-major in data),
    com."""
    head = carray(_ints_at(iprm_at), (_HEAD,))
    nv, nslot = head[1], head[11]
    o = 3 + 6 * nslot + 6 * nv * nslot
    out = carray(_doubles_at(out_at), (o + nv * nv + 3 * nv + 3 * nv + 3,))
    M = carray(_doubles_at(head[13]), (nv * nv,))  # column-major: M[r, c] at r + nv c
    nle = carray(_doubles_at(head[10]), (nv,))
    g = carray(_doubles_at(head[14]), (nv,))
    Jcom = carray(_doubles_at(head[15]), (3 * nv,))  # column-major (3, nv)
    com = carray(_doubles_at(head[16]), (3,))
    for c in range(nv):
        for r in range(c + 1):
            x = M[r + nv * c]
            out[o + nv * r + c] = x
            out[o + nv * c + r] = x
    o += nv * nv
    for i in range(nv):
        out[o + i] = nle[i]
        out[o + nv + i] = g[i]
        out[o + 2 * nv + i] = nle[i] - g[i]
    o += 3 * nv
    for c in range(nv):
        for r in range(3):
            out[o + nv * r + c] = Jcom[r + 3 * c]
    o += 3 * nv
    out[o], out[o + 1], out[o + 2] = com[0], com[1], com[2]


def _address(a: np.ndarray) -> int:
    return int(a.ctypes.data)


def se3_table(placements) -> np.ndarray | None:
    """pinocchio's vector of SE3 ``placements`` (``data.oMf``) as one read-only (n, 12) float64 view
    (per element its column-major rotation, then its translation; ``RobotModel.world_position``), or
    None where its elements are not laid out so (contiguous, ``_SE3`` doubles apart, as
    :func:`_check_layout` asks of the compiled path's ``data.oMf``)."""
    n = len(placements)
    first, last = placements[0], placements[n - 1]
    base = first.rotation.ctypes.data
    if (first.translation.ctypes.data != base + 8 * 9 or last.rotation.ctypes.data != base + 8 * _SE3 * (n - 1)
            or first.rotation.strides != (8, 24)):
        return None
    buf = (ctypes.c_double * (_SE3 * n)).from_address(base)
    buf._owner = placements  # type: ignore[attr-defined]  # the memory's owner lives as long as the view does
    view = np.ctypeslib.as_array(buf).reshape(n, _SE3)
    view.flags.writeable = False
    return view


def _check_layout(model: pin.Model, data: pin.Data) -> None:
    """Refuse a ``data`` whose joint, motion and frame arrays are not laid out as
    :func:`compose` reads them (contiguous SE3 of 12 doubles, Motion of 6, J column-major)."""
    def fail(what: str):
        raise ModelError(f"compiled frames: pinocchio's data.{what} is not laid out as expected "
                         "(contiguous, column-major); use the default path (use_compiled_frames(False))")

    base = _address(data.oMi[0].rotation)
    for i in range(model.njoints):
        M = data.oMi[i]
        if _address(M.rotation) != base + 8 * _SE3 * i or _address(M.translation) != base + 8 * (_SE3 * i + 9) \
                or M.rotation.strides != (8, 24):
            fail("oMi")
    fbase = _address(data.oMf[0].rotation)
    for f in range(model.nframes):
        M = data.oMf[f]
        if _address(M.rotation) != fbase + 8 * _SE3 * f or _address(M.translation) != fbase + 8 * (_SE3 * f + 9):
            fail("oMf")
    for name, seq in (("v", data.v), ("a", data.a)):
        b0 = _address(seq[0].vector)
        if any(_address(seq[i].vector) != b0 + 8 * _MOTION * i for i in range(model.njoints)):
            fail(name)
    if data.J.shape != (6, model.nv) or data.J.strides != (8, 48):
        fail("J")
    if data.nle.strides != (8,):
        fail("nle")
    if data.g.strides != (8,):
        fail("g")
    if data.M.shape != (model.nv, model.nv) or data.M.strides != (8, 8 * model.nv):
        fail("M")
    if data.Jcom.shape != (3, model.nv) or data.Jcom.strides != (8, 24):
        fail("Jcom")
    if data.com[0].strides != (8,):
        fail("com")


class FrameKernel:
    """The compiled frame terms of one (model, data): register frames, then one
    :meth:`compose` per step after ``computeAllTerms``.

    ``floating``: the model's first joint is a free-flyer (selects the CoM drift formula);
    ``inv_mass``: 1 / total mass [1/kg], as ``computeAllTerms`` accumulates it.
    """

    def __init__(self, model: pin.Model, data: pin.Data, *, floating: bool, inv_mass: float) -> None:
        if model.nvExtended != model.nv:
            raise ModelError("compiled frames do not support mimic joints (nvExtended != nv); "
                             "use the default path (use_compiled_frames(False))")
        _check_layout(model, data)
        self.model, self.data = model, data  # data must outlive the addresses held below
        self.nv, self.nj = model.nv, model.njoints
        self._com_mode = COM_FLOATING if floating else COM_FIXED
        head = np.zeros(4 + 4 * self.nj)
        head[0] = inv_mass
        head[1:4] = model.gravity.linear
        for i in range(1, self.nj):
            inertia = model.inertias[i]
            head[4 + 4 * i] = inertia.mass
            head[5 + 4 * i: 8 + 4 * i] = inertia.lever
        self._fhead = head
        self._ptrs = [_address(data.J), _address(data.oMi[0].rotation), _address(data.v[0].vector),
                      _address(data.a[0].vector), _address(data.oMf[0].rotation), _address(data.nle)]
        self._ptrs_model = [_address(data.M), _address(data.g), _address(data.Jcom), _address(data.com[0])]
        self._support: dict[int, list[int]] = {}
        self.frames: list[int] = []  # registered frame ids, in registration order
        self._slot_of: dict[int, list[int]] = {}  # fid -> slot per reference frame (-1: none)
        self.slots: list[tuple[int, int]] = []  # (fid, ref) per slot
        self.jacobians: list[np.ndarray] = []  # per slot, (6, nv) views of the output buffer
        self.drifts: list[np.ndarray] = []  # per slot, (6,) views
        #: counts the rebuilds of the output buffer (a reader of its address follows it)
        self.generation = 0
        self._rebuild()
        warm("the compiled frame terms", self._compose_once, (compose,))  # compile, or load from numba's cache, now

    def __reduce__(self):
        """Copies and pickles rebuild the kernel on the copied (model, data), with the same
        registrations: the addresses it holds belong to its own ``data``."""
        return _rebuilt, (self.model, self.data, self._com_mode == COM_FLOATING, float(self._fhead[0]),
                          list(self.frames), list(self.slots))

    def moved_to(self, model: pin.Model, data: pin.Data) -> FrameKernel:
        """A kernel on (model, data) with this one's registrations, in order (for a robot whose
        ``data`` was replaced, e.g. after adding a frame to its model)."""
        return _rebuilt(model, data, self._com_mode == COM_FLOATING, float(self._fhead[0]), list(self.frames),
                        list(self.slots))

    # ------------------------------------------------------------------ registration
    def _columns(self, joint: int) -> list[int]:
        """The velocity indices of joint ``joint``'s support (the joints from the root to it)."""
        cols = self._support.get(joint)
        if cols is None:
            m = self.model
            cols = [c for j in m.supports[joint] if j > 0
                    for c in range(m.joints[j].idx_v, m.joints[j].idx_v + m.joints[j].nv)]
            self._support[joint] = cols
        return cols

    def has_frame(self, fid: int) -> bool:
        return fid in self._slot_of

    def slot(self, fid: int, ref: int) -> int:
        """The slot of (frame, reference frame); -1 if not registered."""
        s = self._slot_of.get(fid)
        return -1 if s is None else s[ref]

    def register(self, fid: int, ref: int | None = None) -> int:
        """Compose frame ``fid`` (and its Jacobian and drift in ``ref``, if given) at every
        step from now on, and at once for this step; the slot (-1 with no ``ref``). Changes
        the tables, so it belongs outside the control loop (a frame's first use)."""
        if not 0 <= fid < self.model.nframes:
            raise ModelError(f"frame index {fid} out of range (the model has {self.model.nframes} frames)")
        if ref is not None and ref not in (WORLD, LOCAL, LOCAL_WORLD_ALIGNED):
            raise ModelError(f"unknown reference frame {ref!r}: WORLD, LOCAL or LOCAL_WORLD_ALIGNED")
        s = self._slot_of.get(fid)
        if s is None:
            s = self._slot_of[fid] = [-1, -1, -1]
            self.frames.append(fid)
        if ref is not None and s[ref] < 0:
            s[ref] = len(self.slots)
            self.slots.append((fid, ref))
        self._rebuild()
        self.compose()
        return -1 if ref is None else s[ref]

    def _rebuild(self) -> None:
        """The tables and a fresh output buffer for the registered frames (the Jacobians'
        columns outside the support stay zero: the kernel never writes them)."""
        nf, nslot, nv = len(self.frames), len(self.slots), self.nv
        cols = [self._columns(self.model.frames[f].parentJoint) for f in self.frames]
        ip = np.zeros(_HEAD + _REC * nf + sum(len(c) for c in cols), dtype=np.int64)
        ip[:_HEAD] = [nf, nv, self.nj, self.model.nframes, self._com_mode, *self._ptrs, nslot, len(ip),
                      *self._ptrs_model]
        fp = np.zeros(len(self._fhead) + _SE3 * nf)
        fp[: len(self._fhead)] = self._fhead
        at = _HEAD + _REC * nf
        for k, (f, c) in enumerate(zip(self.frames, cols, strict=True)):
            frame = self.model.frames[f]
            ip[_HEAD + _REC * k: _HEAD + _REC * k + 7] = [f, frame.parentJoint, *self._slot_of[f], at, len(c)]
            ip[at: at + len(c)] = c
            at += len(c)
            o = len(self._fhead) + _SE3 * k
            fp[o: o + 9] = frame.placement.rotation.flatten(order="F")
            fp[o + 9: o + 12] = frame.placement.translation
        self._iprm, self._fprm = ip, fp
        j1 = 3 + 6 * nslot + 6 * nv * nslot
        self._out = np.zeros(j1 + nv * nv + 6 * nv + 3)
        self.generation += 1
        #: the compiled call's arguments (:func:`compose`): the three tables' addresses (held
        #: alive by the attributes), replaced with the tables
        self.at = (_address(ip), _address(fp), _address(self._out))
        self.com_drift = self._out[:3]
        self.drifts = [self._out[3 + 6 * s: 9 + 6 * s] for s in range(nslot)]
        j0 = 3 + 6 * nslot
        #: the slots' Jacobians as one (6 nslot, nv) view, slot s's in rows 6 s to 6 s + 5 (rows of
        #: several slots gathered by one indexing)
        self.jacobian_rows = self._out[j0: j0 + 6 * nv * nslot].reshape(6 * nslot, nv)
        self.jacobians = [self.jacobian_rows[6 * s: 6 * (s + 1)] for s in range(nslot)]
        # the model terms' copies (RobotModel's A, nle, g, b, Jcom, com on this path)
        out, o = self._out, j1
        self.A = out[o: o + nv * nv].reshape(nv, nv)
        o += nv * nv
        self.nle, self.g, self.b = out[o: o + nv], out[o + nv: o + 2 * nv], out[o + 2 * nv: o + 3 * nv]
        o += 3 * nv
        self.Jcom = out[o: o + 3 * nv].reshape(3, nv)
        self.com = out[o + 3 * nv: o + 3 * nv + 3]

    @property
    def out(self) -> np.ndarray:
        """The output buffer: [CoM drift (3) | drifts (nslot, 6) | Jacobians (nslot, 6, nv) |
        A (nv, nv) | nle, g, b (nv each) | Jcom (3, nv) | com (3)], replaced when a frame is
        registered (``generation``)."""
        return self._out

    # ------------------------------------------------------------------ per step
    def _compose_once(self) -> None:
        self.compose()

    def compose(self) -> bool:
        """Compose every registered frame's terms and the CoM drift from ``data`` (one call;
        ``computeAllTerms`` must have run at this step's (q, v)); whether the joints' placements
        and velocities were finite (False: a NaN or an infinity in q or v)."""
        return compose(*self.at)


def _rebuilt(model, data, floating, inv_mass, frames, slots) -> FrameKernel:
    """A kernel on (model, data) with the registrations ``frames`` and ``slots`` (in order)."""
    fk = FrameKernel(model, data, floating=floating, inv_mass=inv_mass)
    for fid in frames:
        fk.register(fid)
    for fid, ref in slots:
        fk.register(fid, ref)
    return fk
