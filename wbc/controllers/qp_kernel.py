"""The QP controller's build in compiled code (numba): the eliminated problem of one level.

``build_eliminated`` writes, from one step's model terms, the inequality-only QP over z that
``QpController`` solves in its default configuration (``formulation="eliminated"``, one
weighted level, no hard tasks, no force reference, no plain torque weight). It is
the same problem, term for term, as the general path's ``_fill_common`` + ``_regularise`` +
task costs + ``EqualityElimination.update``/``reduce`` (tests/test_qp_kernel.py compares the
reduced problems, equal to rounding, and the commands); what it saves is the interpreter:
the general path spends ~200 numpy calls of ~1 µs each on arrays of 12-50 rows, where the
arithmetic itself takes a few µs.

The variable reduction is the general path's, in the same LAPACK calls (scipy's, reached from
compiled code through ``scipy.linalg.cython_lapack``): ``getrf`` of A_eqᵀ picks one basic
variable per equality row, and Z = [−B⁻¹N; I], x₀ = [B⁻¹b; 0] in the order (basic, free)
(Nocedal & Wright, Numerical Optimization, section 15.3). Z's identity rows make the
products with it cheap: X Z = X[:, free] + X[:, basic] Z[basic].

The first call compiles (a few seconds, then cached on disk by numba beside this module).
"""

from __future__ import annotations

import llvmlite.binding as llvm
import numpy as np
from numba import njit, types
from numba.extending import get_cython_function_address

#: status codes of :func:`build_eliminated`
OK, DEPENDENT_ROWS = 0, 1
#: internal-force modes (``iprm[3]``): none, the two soles' closed form, the generic SVD path
NO_CHOICE, TWO_SOLES, GENERIC = 0, 1, 2

_SQRT_HALF = np.sqrt(0.5)


def _lapack(name: str, n_args: int):
    """A LAPACK routine of scipy's build (``scipy.linalg.cython_lapack``), callable from
    compiled code (and cacheable: the symbol is bound by name at each import): the
    factorisation is the one ``EqualityElimination`` uses. Every argument is a pointer."""
    llvm.add_symbol(f"wbc_{name}", get_cython_function_address("scipy.linalg.cython_lapack", name))
    return types.ExternalFunction(f"wbc_{name}", types.void(*([types.voidptr] * n_args)))


_getrf = _lapack("dgetrf", 6)  # m n A lda ipiv info
_trtrs = _lapack("dtrtrs", 10)  # uplo trans diag n nrhs A lda B ldb info
# LAPACK's character arguments
_LOWER, _UPPER, _TRANS, _UNIT, _NONUNIT = (
    np.frombuffer(c, dtype=np.uint8).copy() for c in (b"L", b"U", b"T", b"U", b"N")
)


@njit(cache=True)
def _lu_reduce(Aeq, b, pivot_tol, ipiv, perm, Z, x0, Zb, x0b):  # pragma: no cover - compiled
    """Z, x₀ of {x : A x = b}, A = ``Aeq`` (ne, n) factorised in place (as Aᵀ in LAPACK's
    column-major order); False if A's rows are (numerically) dependent. Also Zb = Z[basic]
    (ne, k) and x0b = x₀[basic], the basic variables being perm[:ne] and the free ones
    perm[ne:] (Z[free] = I). ``EqualityElimination.update``, in the same LAPACK calls."""
    ne, n = Aeq.shape
    k = n - ne
    dims = np.array([n, ne, 0, k, 1], dtype=np.int32)  # n, ne, info, k, 1
    _getrf(dims[0:].ctypes, dims[1:].ctypes, Aeq.ctypes, dims[0:].ctypes, ipiv.ctypes, dims[2:].ctypes)
    if dims[2] != 0:
        return False
    dmax, dmin = 0.0, np.inf
    for j in range(ne):
        d = abs(Aeq[j, j])
        dmax, dmin = max(dmax, d), min(dmin, d)
    if not dmin > pivot_tol * dmax:  # also NaN
        return False
    for i in range(n):
        perm[i] = i
    for i in range(ne):  # getrf's row interchanges, in order (1-based)
        p = ipiv[i] - 1
        perm[i], perm[p] = perm[p], perm[i]
    # Zb = −L₁⁻ᵀ L₂ᵀ: L₂ᵀ (ne, k) column-major is Bt (k, ne) row-major
    Bt = np.empty((k, ne))
    for c in range(k):
        for i in range(ne):
            Bt[c, i] = Aeq[i, ne + c]
    _trtrs(_LOWER.ctypes, _TRANS.ctypes, _UNIT.ctypes, dims[1:].ctypes, dims[3:].ctypes, Aeq.ctypes,
           dims[0:].ctypes, Bt.ctypes, dims[1:].ctypes, dims[2:].ctypes)
    for i in range(ne):
        x0b[i] = b[i]
    # x0b = L₁⁻ᵀ U⁻ᵀ b
    _trtrs(_UPPER.ctypes, _TRANS.ctypes, _NONUNIT.ctypes, dims[1:].ctypes, dims[4:].ctypes, Aeq.ctypes,
           dims[0:].ctypes, x0b.ctypes, dims[1:].ctypes, dims[2:].ctypes)
    _trtrs(_LOWER.ctypes, _TRANS.ctypes, _UNIT.ctypes, dims[1:].ctypes, dims[4:].ctypes, Aeq.ctypes,
           dims[0:].ctypes, x0b.ctypes, dims[1:].ctypes, dims[2:].ctypes)
    Z[:] = 0.0
    x0[:] = 0.0
    for c in range(k):
        Z[perm[ne + c], c] = 1.0
    for i in range(ne):
        r = perm[i]
        for c in range(k):
            Zb[i, c] = -Bt[c, i]
            Z[r, c] = Zb[i, c]
        x0[r] = x0b[i]
    return True


@njit(cache=True)
def _times_z(X, perm, ne, Zb, x0b, XZ, Xx):  # pragma: no cover - compiled
    """XZ = X Z and Xx = X x₀ with Z's structure: X[:, free] + X[:, basic] Zb."""
    rows, n = X.shape
    k = n - ne
    Xb = np.empty((rows, ne))
    for i in range(rows):
        for j in range(ne):
            Xb[i, j] = X[i, perm[j]]
        for c in range(k):
            XZ[i, c] = X[i, perm[ne + c]]
    XZ += Xb @ Zb
    Xx[:] = Xb @ x0b


@njit(cache=True)
def _two_soles(H, g, K, Jc, nle, geo, prm, iprm):  # pragma: no cover - compiled
    """The internal-force terms of two plane contacts (``QpController._internal_two_planes``,
    term for term); False, with nothing added, if their centres coincide."""
    nv = K.shape[1] - Jc.shape[0]
    nb = iprm[0]
    na = nv - nb
    axis = geo[1, 0] - geo[0, 0]
    nrm = np.sqrt(axis @ axis)
    if nrm <= 1e-6:
        return False
    axis = axis / nrm
    u0 = geo[0, 1:].T @ axis
    u1 = geo[1, 1:].T @ axis
    s0, s1, o1 = iprm[4], iprm[5], iprm[6]
    w = prm[2]
    if w > 0:
        for a in range(3):
            for c in range(3):
                e = 1.0 if a == c else 0.0
                H[s0 + a, s0 + c] += w * (e - u0[a] * u0[c])
                H[s1 + a, s1 + c] += w * (e - u1[a] * u1[c])
    wtb = prm[3]
    if wtb > 0:
        # T = N2ᵀ Jc,u (2, na), N2 the squeeze along the axis and the twist about it
        T = np.zeros((2, na))
        for a in range(3):
            for i in range(na):
                T[0, i] += _SQRT_HALF * (u0[a] * Jc[a, nb + i] - u1[a] * Jc[o1 + a, nb + i])
                T[1, i] += _SQRT_HALF * (u0[a] * Jc[3 + a, nb + i] - u1[a] * Jc[o1 + 3 + a, nb + i])
        _tie_break(H, g, K, nle, T, wtb, nb)
    return True


@njit(cache=True)
def _tie_break(H, g, K, nle, T, wtb, nb):  # pragma: no cover - compiled
    """H, g += the cost w_tb ‖T τ(x)‖², τ(x) = K x + nle_u, T (r, na)."""
    R = (T @ K) * np.sqrt(wtb)
    H += R.T @ R
    r0 = (T @ nle[nb:]) * np.sqrt(wtb)
    g += r0 @ R


@njit(cache=True)
def _internal_forces(H, g, K, Jc, nle, geo, mblk, prm, nb):  # pragma: no cover - compiled
    """The internal-force terms of any contact set (``QpController._internal``, term for
    term). ``mblk[i]`` = (start of contact i's moments in x, their count (0: none), the step
    of their axes among (x, y, z), whether contact i takes part in the choice)."""
    m = Jc.shape[0]
    nv = K.shape[1] - m
    n_c = geo.shape[0]
    k = 0
    total = np.zeros(3)
    for i in range(n_c):
        if mblk[i, 3]:
            k += 1
            total += geo[i, 0]
    w, wtb = prm[2], prm[3]
    n_mom = 0
    for i in range(n_c):
        n_mom += mblk[i, 1]
    # [Jc,bᵀ; C_int]: its null space is the internal forces the tie-break chooses among
    Mst = np.zeros((nb + n_mom, m))
    for i in range(nb):
        for j in range(m):
            Mst[i, j] = Jc[j, i]
    r = nb
    for i in range(n_c):
        nm = mblk[i, 1]
        if nm == 0:
            continue
        s0, step = mblk[i, 0], mblk[i, 2]
        axis = (total - geo[i, 0]) / (k - 1) - geo[i, 0]
        nrm2 = axis @ axis
        if nrm2 > 1e-12:
            u = geo[i, 1:].T @ axis
            for a in range(nm):
                for c in range(nm):
                    pa, pc = a * step, c * step
                    pb = (1.0 if pa == pc else 0.0) - u[pa] * u[pc] / nrm2
                    if w > 0:
                        H[s0 + a, s0 + c] += w * pb
                    Mst[r + a, s0 - nv + c] = pb
        r += nm
    if not wtb > 0:
        return
    _, sv, Vt = np.linalg.svd(Mst)
    rank = 0
    for v in sv:
        if v > 1e-9 * max(sv[0], 1e-300):
            rank += 1
    if rank >= m:
        return
    N2 = np.ascontiguousarray(Vt[rank:].T)  # (m, r): the internal forces left free
    Jcu = np.ascontiguousarray(Jc[:, nb:])
    T = np.ascontiguousarray((Jcu.T @ N2).T)  # (r, na), sign dropped: only its span matters
    _tie_break(H, g, K, nle, T, wtb, nb)


@njit(cache=True)
def build_eliminated(A_rb, nle, Jc, drift, Jt, rt, wt, fidx, fw, fref, geo, mblk, tau_max, prm, iprm,
                     C, lo, up, H, g, K, Aeq, perm, Z, x0, Hz, gz, Cz, lz, uz):  # pragma: no cover - compiled
    """The eliminated QP of one step; returns a status (``OK``, or ``DEPENDENT_ROWS``: then
    nothing downstream of it is valid).

    Inputs: the rigid-body terms ``A_rb`` (nv, nv) and ``nle``; the stacked contact
    Jacobians ``Jc`` (m, nv) and drifts; the stacked task rows ``Jt`` (r, nv), their
    residuals ``rt`` = f* − J̇v and weights ``wt``; the contact-force tasks' components as
    indices of x ``fidx``, weights ``fw`` and targets ``fref``; for the internal-force
    choice, each contact's centre and rotation ``geo`` (n_c, 4, 3) and its moment block
    ``mblk`` (n_c, 4) (see :func:`_internal_forces`); ``prm`` = (ε_a, paper energy 0/1,
    w_int, w_tb, pivot tolerance); ``iprm`` = (n_base, first torque row of C, torque limits
    0/1, internal-force mode, then for ``TWO_SOLES`` the start of each contact's moments in
    x and the offset in f of the second contact).
    In/out: ``C``, ``lo``, ``up`` the layout's inequality rows (constant contact rows, f_z
    and joint-limit bounds written by the caller; the torque rows are written here).
    Out: ``Aeq`` the equality rows (factorised), H, g (n), K (na, n) the torque map
    τ = K x + nle_u, Z, x₀ and the reduced QP Hz, gz, Cz, lz, uz.
    """
    nv = A_rb.shape[0]
    m = Jc.shape[0]
    n = nv + m
    nb = iprm[0]
    na = nv - nb
    ne = nb + m
    # A_eq (ne, n): the base dynamics rows [A_b, −Jc,bᵀ] and the contact rows [Jc, 0]
    b = np.empty(ne)
    for j in range(nb):
        for i in range(nv):
            Aeq[j, i] = A_rb[j, i]
        for i in range(m):
            Aeq[j, nv + i] = -Jc[i, j]
        b[j] = -nle[j]
    for j in range(m):
        for i in range(nv):
            Aeq[nb + j, i] = Jc[j, i]
        for i in range(m):
            Aeq[nb + j, nv + i] = 0.0
        b[nb + j] = -drift[j]
    k = n - ne
    Zb, x0b = np.empty((ne, k)), np.empty(ne)
    ipiv = np.empty(ne, dtype=np.int32)
    if not _lu_reduce(Aeq, b, prm[4], ipiv, perm, Z, x0, Zb, x0b):
        return DEPENDENT_ROWS
    # the torque map: K = [A_u, −Jc,uᵀ], τ = K x + nle_u
    for i in range(na):
        for j in range(nv):
            K[i, j] = A_rb[nb + i, j]
        for j in range(m):
            K[i, nv + j] = -Jc[j, nb + i]
    r_tau = iprm[1]
    if iprm[2]:
        for i in range(na):
            C[r_tau + i, :] = K[i]
            lo[r_tau + i] = -tau_max[i] - nle[nb + i]
            up[r_tau + i] = tau_max[i] - nle[nb + i]
    # costs: Σ w ‖J q̈ + J̇v − f*‖² + ε_a (q̈ᵀ A q̈ + 2 nleᵀ q̈)
    WJ = Jt * wt.reshape(-1, 1)
    Hq = Jt.T @ WJ
    gq = rt @ WJ
    ea = prm[0]
    paper = prm[1] != 0.0
    H[:] = 0.0
    g[:] = 0.0
    for i in range(nv):
        for j in range(nv):
            H[i, j] = Hq[i, j] + ea * A_rb[i, j]
        g[i] = ea * nle[i] - gq[i] if paper else -gq[i]
    for i in range(fidx.shape[0]):  # Σ w ‖f_sel − f_target‖²
        j = fidx[i]
        H[j, j] += fw[i]
        g[j] -= fw[i] * fref[i]
    mode = iprm[3]
    if mode == TWO_SOLES and not _two_soles(H, g, K, Jc, nle, geo, prm, iprm):
        mode = GENERIC  # coincident centres: the generic path, as the numpy build does
    if mode == GENERIC:
        _internal_forces(H, g, K, Jc, nle, geo, mblk, prm, nb)
    # the reduced problem over z, x = x₀ + Z z: Hz = Zᵀ H Z, gz = Zᵀ (g + H x₀), C Z, C x₀
    HZ, Hx = np.empty((n, k)), np.empty(n)
    _times_z(H, perm, ne, Zb, x0b, HZ, Hx)
    for c in range(k):
        f = perm[ne + c]
        for c2 in range(k):
            Hz[c, c2] = HZ[f, c2]
    HZb = np.empty((ne, k))
    gb = np.empty(ne)
    for i in range(ne):
        HZb[i] = HZ[perm[i]]
        gb[i] = g[perm[i]] + Hx[perm[i]]
    Hz += Zb.T @ HZb
    for c in range(k):
        f = perm[ne + c]
        gz[c] = g[f] + Hx[f]
    gz += gb @ Zb
    Cx = np.empty(C.shape[0])
    _times_z(C, perm, ne, Zb, x0b, Cz, Cx)
    for i in range(C.shape[0]):
        lz[i] = lo[i] - Cx[i]
        uz[i] = up[i] - Cx[i]
    return OK


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`build_eliminated` for the argument types
    the controller passes, outside any control loop: a first call in the loop would take
    the compile time (seconds) as one step. The controller calls it at construction."""
    global _warm
    if _warm:
        return
    nv, m, n_in = 7, 6, 3
    n, ne = nv + m, 6 + m
    rng = np.random.default_rng(0)
    f = np.zeros
    build_eliminated(np.eye(nv), f(nv), rng.standard_normal((m, nv)), f(m), f((1, nv)), f(1), f(1),
                     f(0, dtype=np.int64), f(0), f(0), f((1, 4, 3)), f((1, 4), dtype=np.int64),
                     f(1), np.array([1e-7, 1.0, 0.0, 0.0, 1e-10]), np.array([6, 0, 0, 0, 0, 0, 0], dtype=np.int64),
                     f((n_in, n)), f(n_in), f(n_in), f((n, n)), f(n), f((1, n)), f((ne, n)), f(n, dtype=np.int64),
                     f((n, n - ne)), f(n), f((n - ne, n - ne)), f(n - ne), f((n_in, n - ne)), f(n_in), f(n_in))
    _warm = True


_warm = False
