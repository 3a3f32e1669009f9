"""Compiled compositions of the analytic kernels (numba): a step's first solve with its section
V.A rows and expected wrenches (:func:`first_step`), and a torque-limit pass of step 6, the terms
over the free joints (:func:`restrict`) and steps 2-5 on them (:func:`resolve_pass`), and the
candidates' scores (:func:`candidate_scores`, the same on both paths).

:func:`first_step` fills the compiled task and contact terms (``qp.terms.fill_terms``), makes the
V.A rows (``wbc.internal_forces``' kernels, into the contact set's kept buffer) and runs
``analytic_kernel.first_solve`` (steps 1-5, and the expected wrenches) on them: one call from
Python per step on the fast path, its integers in one array (:func:`step_ints`).

Step 6's logic (which joints to fix or release, the candidates and their scores) is
``analytic_saturation``'s, the same on both paths; a pass of the fast path runs here, composing
the kernels of ``analytic_kernel`` (W_f⁺ from null(W)'s basis, the motion torque, the
reaction-force control), where the reference path composes ``wbc.linalg`` and numpy. Both take the
restricted terms from :func:`restrict` (``StepTerms.restricted``). ``tests/test_analytic_fast.py``
pins the two paths equal on saturated steps.

numba's disk cache keys a kernel by its own file: after editing a kernel of ``analytic_kernel``,
``analytic_clamp``, ``analytic_posture``, ``wbc.linalg_compiled``, ``wbc.internal_forces`` or
``qp.terms`` (``fill_terms``) that this module calls, change this file too (this line counts:
revision, the first level by W⁺ Yᵀ where the contacts fix the base, a pass's posture rows from PhiS,
``upper_inverse`` by rows, one eigenvalue bound ``inv_eig_low``, a pass's posture least squares by
W_f⁺ and Woodbury, its ‖C‖ gate, ``_split_clear``, ``pivoted_chol``'s trailing update by rows,
``tree_inverse``'s norms vectorised, the bounds' norms without temporaries, ``fro_norm``, ``pinv_null``'s
bounds by ``psd_top_bound`` / ``inv_eig_low``, the clamp's C G by rows,
``lower_solve_inplace``, ``tree_inverse``'s test by ``inv_eig_low``, the force tasks' ``qr_lstsq``, the clamp
whitened by Q's Cholesky factor and ``gram_pinv``, one QR least squares ``qr_least_squares``), or an
installed cache keeps the former kernels;
in a working tree, clearing ``wbc/controllers/__pycache__/analytic_pass*.nb[ic]`` does the same.
"""

from __future__ import annotations

import numpy as np
from numba import carray, njit

from .. import jit
from ..frames import _doubles_at, _ints_at
from ..internal_forces import va_axes, va_rows
from . import analytic_kernel
from .analytic_kernel import clamp, first_solve, motion_torque, pinv_null, restricted_null
from .qp.table import _address
from .qp.terms import fill_terms

#: the fixed head of first_step's integers ``ip`` (:func:`step_ints`): fill, nb, va_on, clamp on,
#: clamp iterations, n_s + 1, n_p, n_c; the variable part (:func:`unpack_ints`) follows
IP_HEAD = 8


def step_ints(fill: bool, nb: int, va_on: bool, clamp_on: bool, iters: int, lev: np.ndarray, post: np.ndarray,
              layout: tuple) -> np.ndarray:
    """first_step's integers ``ip`` (int64) in one array: the head (``IP_HEAD``: fill the compiled
    terms first, the base's dofs nb, make the V.A rows, clamp on, clamp iterations, n_s + 1, n_p,
    n_c), then the strict levels' boundaries ``lev`` (n_s + 1,), the posture levels' ``post``
    (n_p, 3) and the V.A layout (flags, offsets (n_c,), mom (n_c, 3), rowflag (n_c,);
    ``wbc.internal_forces.va_layout``)."""
    flags, offsets, mom, rowflag = layout[:4]
    head = [int(fill), nb, int(va_on), int(clamp_on), iters, lev.shape[0], post.shape[0], flags.shape[0]]
    return np.concatenate([np.array(head, dtype=np.int64), lev, post.ravel(), flags, offsets, mom.ravel(),
                           rowflag]).astype(np.int64)


@njit(cache=True)
def unpack_ints(ip):  # pragma: no cover - compiled
    """Views of :func:`step_ints`' array: (lev (n_s + 1,), post (n_p, 3), first_solve's iprm (clamp on,
    iterations), flags, offsets (n_c,), mom (n_c, 3), rowflag (n_c,))."""
    nl, npost, nc = ip[5], ip[6], ip[7]
    a = IP_HEAD + nl
    b = a + 3 * npost
    return (ip[IP_HEAD:a], ip[a:b].reshape((npost, 3)), ip[3:5], ip[b:b + nc], ip[b + nc:b + 2 * nc],
            ip[b + 2 * nc:b + 5 * nc].reshape((nc, 3)), ip[b + 5 * nc:b + 6 * nc])


#: first_step's arrays, in the order of its address table (:func:`step_table`)
STEP_ARRAYS = ("t", "fv", "A", "b", "g", "Jc", "dJc", "Jt", "rt", "Cf", "tf", "geo", "axes", "ci", "C", "d", "fz", "ip",
               "fp", "tree")
_INT_ARRAYS = (0, 16, 17, 19)  # the int64 ones (t, fz, ip, tree); the others are float64


def step_table(arrays: list) -> np.ndarray:
    """first_step's address table (int64 (4 n,)) of ``arrays`` (:data:`STEP_ARRAYS`' order; each
    C-contiguous): per array, its data's address and its shape padded to 3. The caller keeps the
    arrays alive (and where they are) while it uses the table."""
    pt = np.zeros(4 * len(STEP_ARRAYS), dtype=np.int64)
    for i, a in enumerate(arrays):
        point(pt, i, a)
    return pt


def point(pt: np.ndarray, i: int, a: np.ndarray) -> None:
    """Record ``i`` of the address table ``pt`` (:func:`step_table`) at array ``a``."""
    want = np.int64 if i in _INT_ARRAYS else np.float64
    if a.dtype != want or not a.flags.c_contiguous or a.ndim > 3:
        raise TypeError(f"first_step's {STEP_ARRAYS[i]} must be a C-contiguous {want.__name__} array of at most "
                        f"3 dimensions, got {a.dtype} {a.shape} (C-contiguous: {a.flags.c_contiguous})")
    pt[4 * i] = _address(a.reshape(-1))  # a view: the same data
    pt[4 * i + 1:4 * i + 4] = (*a.shape, 1, 1, 1)[:3]


@njit(cache=True, inline="always")
def _f1(pt, i):  # pragma: no cover - compiled
    return carray(_doubles_at(pt[4 * i]), (pt[4 * i + 1],))


@njit(cache=True, inline="always")
def _f2(pt, i):  # pragma: no cover - compiled
    return carray(_doubles_at(pt[4 * i]), (pt[4 * i + 1], pt[4 * i + 2]))


@njit(cache=True, inline="always")
def _f3(pt, i):  # pragma: no cover - compiled
    return carray(_doubles_at(pt[4 * i]), (pt[4 * i + 1], pt[4 * i + 2], pt[4 * i + 3]))


@njit(cache=True, inline="always")
def _i1(pt, i):  # pragma: no cover - compiled
    return carray(_ints_at(pt[4 * i]), (pt[4 * i + 1],))


@njit(cache=True, inline="always")
def _i2(pt, i):  # pragma: no cover - compiled
    return carray(_ints_at(pt[4 * i]), (pt[4 * i + 1], pt[4 * i + 2]))


@njit(cache=True)
def step_arrays(pt):  # pragma: no cover - compiled
    """Views of the arrays of the address table ``pt`` (:func:`step_table`), :data:`STEP_ARRAYS`' order."""
    return (_i1(pt, 0), _f1(pt, 1), _f2(pt, 2), _f1(pt, 3), _f1(pt, 4), _f2(pt, 5), _f1(pt, 6), _f2(pt, 7),
            _f1(pt, 8), _f2(pt, 9), _f1(pt, 10), _f3(pt, 11),
            _f2(pt, 12), _f2(pt, 13), _f2(pt, 14), _f1(pt, 15), _i1(pt, 16), _i1(pt, 17), _f1(pt, 18), _i2(pt, 19))


@njit(cache=True, error_model="numpy")
def first_step(pt, q, v, tau_max):  # pragma: no cover - compiled
    """The fast path's steps 1-5 in one call, on the arrays of the address table ``pt``
    (:func:`step_table`; one argument for nineteen: numba converts each argument at every call):
    where ``ip[0]``, the compiled terms at (q, v) (``qp.terms.fill_terms`` of the table ``t``,
    ``fv``: into Jc, dJc, Jt, rt, tf and geo); the V.A rows (where ``ip[2]``: ``va_axes`` and
    ``va_rows`` of the contacts' placements ``geo`` (n, 4, 3): the centre, then the rotation's rows,
    with the layout of ``ip`` into ``axes`` (n, 3) and ``ci`` (2n, m); else ``ci`` is the rows
    themselves); then ``first_solve`` on them. ``ip``: the integers (:func:`step_ints`); ``fp``:
    rank_tol, then first_solve's ``rcond``; ``tree`` A's sparsity (``RobotModel.dof_tree``); A, b, g,
    Jc, dJc, Jt, rt, Cf, tf, C, d, fz and ``tau_max`` are first_solve's. Returns first_solve's
    outputs (its flat terms array with the wrenches G τ + f0 (9): ``unpack_terms``), then the number
    of V.A rows in ``ci`` and the largest of the strict levels' errors (0 without a strict level;
    where the status is 0)."""
    t, fv, A, b, g, Jc, dJc, Jt, rt, Cf, tf, geo, axes, ci, C, d, fz_col, ip, fp, tree = step_arrays(pt)
    if ip[0]:
        fill_terms(t, fv, q, v)
    lev, post, iprm, flags, offsets, mom, rowflag = unpack_ints(ip)
    if ip[2]:
        va_axes(geo[:, 0], flags, axes)
        Ci = ci[:va_rows(axes, np.ascontiguousarray(geo[:, 1:]), rowflag, offsets, mom, ci)]
    else:
        Ci = ci[:ci.shape[0]]
    st, tau, n_active, err, qdd, scale, n_over, nz, out = first_solve(
        A, b, g, Jc, dJc, ip[1], Jt, rt, lev, post, Cf, tf, np.ascontiguousarray(Ci), C, d, fz_col, fp[0], fp[1:],
        iprm, tau_max, tree)
    e = 0.0
    if st == 0:  # out's tail: each strict level's error (n_s,), then the wrenches (m,)
        n, m = out.shape[0], Jc.shape[0]
        for i in range(n - m - (lev.shape[0] - 1), n - m):
            e = max(e, out[i])
    return st, tau, n_active, err, qdd, scale, n_over, nz, out, Ci.shape[0], e


@njit(cache=True, error_model="numpy")
def restrict(W, PhiS, G, f0, qdd0, X, F, free, tau_fixed):  # pragma: no cover - compiled
    """The step's terms over the free joints (bool (k,)), the fixed ones' torque at ``tau_fixed``
    (k,; its free entries are ignored) moved into the known terms, τ = E_s τ_s + E_f τ_f:
    (W_f = E_fᵀ W E_f (27), PhiS E_f, G E_f, f0 + G E_s τ_s (9), q̈0 + PhiS E_s τ_s (10),
    X E_f (23), F − X E_s τ_s (21)) of W (k, k), PhiS (nv, k), G (m, k), f0 (m,), q̈0 (nv,),
    X (r, k), F (r,)."""
    fi = np.flatnonzero(free)
    si = np.flatnonzero(~free)
    ts = tau_fixed[si]
    kf = fi.shape[0]
    Wf = np.empty((kf, kf))
    for a in range(kf):
        for b in range(kf):
            Wf[a, b] = W[fi[a], fi[b]]
    Pf, Ps = _split_columns(PhiS, fi, si)
    Gf, Gs = _split_columns(G, fi, si)
    Xf, Xs = _split_columns(X, fi, si)
    return Wf, Pf, Gf, f0 + Gs @ ts, qdd0 + Ps @ ts, Xf, F - Xs @ ts


@njit(cache=True, error_model="numpy")
def _split_columns(M, fi, si):  # pragma: no cover - compiled
    """(M's columns fi, M's columns si), each C-contiguous, of M (n, k)."""
    n = M.shape[0]
    Mf = np.empty((n, fi.shape[0]))
    Ms = np.empty((n, si.shape[0]))
    for i in range(n):
        for a in range(fi.shape[0]):
            Mf[i, a] = M[i, fi[a]]
        for a in range(si.shape[0]):
            Ms[i, a] = M[i, si[a]]
    return Mf, Ms


@njit(cache=True, error_model="numpy")
def restricted_posture(post, kf):  # pragma: no cover - compiled
    """The posture levels' ``post`` (n_p, 3) over kf free joints: a level flagged every actuated
    joint (post[i, 2]) becomes 1 where its rows are the free joints (Y = W_f), else 2 (W's free
    columns: null(Y) = range(Z_f))."""
    pf = post.copy()
    for i in range(post.shape[0]):
        if post[i, 2]:
            pf[i, 2] = 1 if kf == post[i, 1] - post[i, 0] else 2
    return pf


@njit(cache=True, error_model="numpy")
def resolve_pass(W, PhiS, G, f0, qdd0, X, F, lev, Jp, dJp, fsp, post, Z, free, tau_fixed, Cf, tf, Ci, C, d,
                 fz_col, clamp_on, rank_tol, rcond, iters):  # pragma: no cover - compiled
    """Steps 2-5 over the free joints (bool (k,)) of the step's terms (as :func:`restrict` takes
    them; the strict levels' boundaries ``lev``), the fixed joints at ``tau_fixed`` (k,).

    Jp, dJp, fsp: the posture levels stacked, level i rows post[i, 0]:post[i, 1], post[i, 2] = 1
    when its J is every actuated joint; Z (k, z): null(W)'s basis, from which null(W_f)'s
    (``restricted_null``) and W_f⁺ (``pinv_null``); Cf, tf, Ci: the contact-force tasks' and the
    V.A rows (``motion_torque``); C, d, fz_col: the contact conditions, applied when ``clamp_on``
    (``clamp``); ``rcond``: the task, posture, internal and weighted thresholds, clamp margin,
    regularisation, violation and new-violation tolerances (``first_solve``'s); ``iters``: the
    clamp's passes.

    Returns (status, τ (k,), active rows, max |X Δτ| of the clamp, rank of W_f); status 3 or 4
    (``analytic_kernel.STATUS``): W_f⁺ is not vouched for here, the caller takes the reference's."""
    k = free.shape[0]
    Wf, PhiSf, Gf, f0f, qdd0f, Xf, Ff = restrict(W, PhiS, G, f0, qdd0, X, F, free, tau_fixed)
    kf = Wf.shape[0]
    tau = tau_fixed.copy()
    st, Zf = restricted_null(Z, free)
    if st:
        return st, tau, 0, 0.0, 0
    st, Wpf = pinv_null(Wf, Zf, rank_tol)
    if st:
        return st, tau, 0, 0.0, 0
    tau_f = motion_torque(Wpf, Zf, Xf, Ff, lev, PhiSf, qdd0f, Jp, dJp, fsp, restricted_posture(post, kf), Gf, f0f,
                          Cf, tf, Ci, rcond[0], rcond[1], rcond[2], None, np.flatnonzero(~free))
    n_active, err = 0, 0.0
    if clamp_on:
        tau_f, n_active, err = clamp(C, d, fz_col, Gf, f0f, Wf, tau_f, Xf, rcond[4], rcond[5], iters, rcond[6],
                                     rcond[7], rcond[3])
    j = 0
    for i in range(k):
        if free[i]:
            tau[i] = tau_f[j]
            j += 1
    return 0, tau, n_active, err, kf - Zf.shape[1]


@njit(cache=True, error_model="numpy")
def level_errors_at(J, dJ, fs, lev, qdd):  # pragma: no cover - compiled
    """Each strict level's max |J q̈ + J̇v − f*| (n_s,) [m/s², rad/s²] at q̈ (nv,): the levels' rows
    stacked, J (r, nv), J̇v, f* (r,), level i rows lev[i]:lev[i + 1] (a NaN propagates)."""
    n_s = lev.shape[0] - 1
    out = np.zeros(n_s)
    if J.shape[0] == 0:
        return out
    Jq = J @ qdd
    for i in range(n_s):
        for j in range(lev[i], lev[i + 1]):
            e = abs(Jq[j] + dJ[j] - fs[j])
            if not e <= out[i]:
                out[i] = e
    return out


@njit(cache=True, error_model="numpy")
def level_scales(dJ, fs, lev):  # pragma: no cover - compiled
    """Each level's max |f* − J̇v| (n_s,) [m/s², rad/s²], the scale of its error's tolerance
    (``analytic_limits.level_scale``), of the stacked J̇v, f* (r,), level i rows lev[i]:lev[i + 1]."""
    n_s = lev.shape[0] - 1
    out = np.zeros(n_s)
    for i in range(n_s):
        for j in range(lev[i], lev[i + 1]):
            e = abs(fs[j] - dJ[j])
            if not e <= out[i]:
                out[i] = e
    return out


@njit(cache=True, error_model="numpy")
def candidate_scores(taus, PhiS, qdd0, G, f0, C, d, J, dJ, fs, lev, degraded_tol, cond_on,
                     violation_tol):  # pragma: no cover - compiled
    """Step 6's scores of the torque candidates ``taus`` (n_c, k) (``analytic_limits.scores``):
    (n_c, cond_on + n_s), per candidate the contact conditions' largest violation max(C f − d, 0)
    [N, N·m] of f = G τ + f0 (9) (C (n, m), d (n,); where ``cond_on``), then each strict level's
    :func:`level_errors_at` at q̈ = PhiS τ + q̈0 (10); an entry within its tolerance
    (``violation_tol``; a level's ``degraded_tol · (1 + max|f* − J̇v|)``, :func:`level_scales`) is 0."""
    n_c = taus.shape[0]
    n_s = lev.shape[0] - 1
    c0 = 1 if cond_on else 0
    level_tol = degraded_tol * (1.0 + level_scales(dJ, fs, lev))
    out = np.zeros((n_c, c0 + n_s))
    for c in range(n_c):
        tau = np.ascontiguousarray(taus[c])
        if cond_on:
            viol = C @ (G @ tau + f0) - d  # (9), Fig. 2
            v = 0.0
            for x in viol:
                if not x <= v:
                    v = x
            out[c, 0] = v if v > violation_tol else 0.0
        errs = level_errors_at(J, dJ, fs, lev, PhiS @ tau + qdd0)  # (10)
        for i in range(n_s):
            out[c, c0 + i] = errs[i] if errs[i] > level_tol[i] else 0.0
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) this module's kernels for the types the controller passes."""
    rng = np.random.default_rng(0)
    nv, k, m = 8, 2, 6
    B = rng.standard_normal((k, k))
    W = B @ B.T + np.eye(k)
    PhiS, G, X = rng.standard_normal((nv, k)), rng.standard_normal((m, k)), rng.standard_normal((1, k))
    free = np.array([True, False])
    tau = np.ones(k)
    restrict(W, PhiS, G, np.zeros(m), np.zeros(nv), X, np.zeros(1), free, tau)
    B = rng.standard_normal((nv, nv))
    A = B @ B.T + nv * np.eye(nv)
    Jc, z, i2 = rng.standard_normal((m, nv)), np.zeros(nv), np.array([1, 1])
    geo = np.zeros((2, 4, 3))
    geo[:, 1:] = np.eye(3)
    geo[1, 0, 0] = 0.2
    mom = np.array([[0, 1, 2], [-1, -1, -1]])
    layout = (i2, np.array([0, 3]), mom, i2)
    t0, fv0 = np.zeros(1, dtype=np.int64), np.zeros(1)
    fp = np.array([1e-8, 1e-6, 1e-8, 1e-8, 1e-9, 0.0, 1e-6, 1e-9, 1e-6])  # rank_tol, then first_solve's rcond
    for va_on in (True, False):
        ip = step_ints(False, 6, va_on, True, 8, np.array([0, 1]), np.array([[1, 2, 0]]), layout)
        arrays = [t0, fv0, A, z, z, Jc, np.zeros(m), np.ones((2, nv)), np.ones(2), np.zeros((0, m)), np.zeros(0), geo,
                  np.zeros((2, 3)), np.zeros((4, m)), np.vstack([np.eye(m), -np.eye(m)]), -np.ones(2 * m),
                  np.zeros(2 * m, dtype=np.int64), ip, fp, np.array([np.arange(nv) - 1, np.full(nv, nv)])]
        first_step(step_table(arrays), z, z, np.ones(nv - 6))
        step_arrays(step_table(arrays))
    Cc = np.vstack([np.eye(m), -np.eye(m)])
    resolve_pass(W, PhiS, G, np.zeros(m), np.zeros(nv), X, np.zeros(1), np.array([0, 1]), np.ones((1, nv)),
                 np.zeros(1), np.zeros(1), np.array([[0, 1, 0]]), np.zeros((k, 0)), free, tau, np.zeros((0, m)),
                 np.zeros(0), np.zeros((0, m)), Cc, np.ones(2 * m), np.zeros(2 * m, dtype=np.int64), True, 1e-8,
                 np.array([1e-6, 1e-8, 1e-8, 1e-9, 0.0, 1e-6, 1e-9, 1e-6]), 8)
    Jl = np.ones((1, nv))
    for cond_on, Jw in ((True, Jl), (False, Jl[:0])):
        candidate_scores(np.ones((2, k)), PhiS, np.zeros(nv), G, np.zeros(m), Cc, np.ones(2 * m), Jw, np.zeros(1),
                         np.zeros(1), np.array([0, Jw.shape[0]]), 1e-6, cond_on, 1e-6)
    level_scales(np.zeros(1), np.zeros(1), np.array([0, 1]))


def _warm_all() -> None:
    analytic_kernel.warm_up()
    warm_up()


#: every compiled kernel of the analytic controller's step
KERNELS = tuple(f for f in (*vars(analytic_kernel).values(), unpack_ints, step_arrays, first_step, restrict,
                            _split_columns, restricted_posture, resolve_pass, level_errors_at, level_scales,
                            candidate_scores)
                if hasattr(f, "stats"))
# at import, never inside a control loop; a cold start says so on the console
jit.warm("the analytic controller", _warm_all, KERNELS)
