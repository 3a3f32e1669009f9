"""The QP controller's build in compiled code (numba): the eliminated problem of one level.

``build_eliminated`` writes, from one step's model terms, the inequality-only QP over z that
``QpController`` solves in its default configuration (``formulation="eliminated"``, one
weighted level, no hard tasks, no force reference, no plain torque weight). It is
the same problem, term for term, as the general build's ``rows.fill_common`` +
``costs.regularise`` + task costs + ``EqualityElimination.update``/``reduce``
(tests/test_qp_kernel.py compares the reduced problems, equal to rounding, and the
commands); what it saves is the interpreter: the general build makes some 200 numpy calls
of ~1 µs each on arrays of 12-50 rows, where the arithmetic itself takes a few µs.

Each formula once: the equality assembly (:func:`assemble_equalities`), the torque map
(:func:`torque_map`, :func:`torque_bounds`), the V.A internal-force terms (:func:`two_soles`,
:func:`internal_forces`, :func:`tie_break`) and the LU variable reduction
(``wbc.solvers.elimination.lu_reduce``) are small compiled functions that this build and
the general (numpy) build both call; :func:`warm_up` compiles them for both callers.

The variable reduction is the general build's (``lu_reduce``: LAPACK's ``getrf`` of A_eqᵀ, as
compiled loops, picks one basic variable per equality row), and Z = [−B⁻¹N; I], x₀ = [B⁻¹b; 0]
in the order (basic, free) (Nocedal & Wright, Numerical Optimization, section 15.3). Z's
identity rows make the products with it cheap: X Z = X[:, free] + X[:, basic] Z[basic].

The first call compiles (a few seconds, then cached on disk by numba beside this module).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ...internal_forces import va_axes
from ...linalg_qr import null_space
from ...solvers.elimination import lu_reduce
from .config import COINCIDENT, COINCIDENT_SQ, RANK_TOL

#: status codes of :func:`build_eliminated`
OK, DEPENDENT_ROWS = 0, 1
#: internal-force modes (``iprm[3]``): none, the two soles' closed form, the generic null-space path
NO_CHOICE, TWO_SOLES, GENERIC = 0, 1, 2

_SQRT_HALF = np.sqrt(0.5)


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
def _times_z_sparse(X, perm, ne, Zb, x0b, XZ, Xx):  # pragma: no cover - compiled
    """XZ = X Z and Xx = X x₀ as :func:`_times_z`, row by row over each row's nonzero basic
    columns only (a contact row of C has one to three nonzeros: the rows of sparse X)."""
    rows, n = X.shape
    k = n - ne
    for i in range(rows):
        for c in range(k):
            XZ[i, c] = X[i, perm[ne + c]]
        s = 0.0
        for j in range(ne):
            a = X[i, perm[j]]
            if a != 0.0:
                for c in range(k):
                    XZ[i, c] += a * Zb[j, c]
                s += a * x0b[j]
        Xx[i] = s


@njit(cache=True)
def task_costs(Jt, rt, wt, ea, paper, A_rb, nle, H, g):  # pragma: no cover - compiled
    """H = Σ_r w_r J_rᵀ J_r + ε_a A and g = ε_a nle − Σ_r w_r r_r J_r (without ε_a nle unless
    ``paper``) on the first nv rows and columns, zero elsewhere: the cost
    Σ w ‖J q̈ + J̇v − f*‖² + ε_a (q̈ᵀ A q̈ + 2 nleᵀ q̈), each task row's outer product over its
    nonzero columns only (a posture row has one, an orientation row a handful), on the upper
    triangle; the lower one is then its copy (A is symmetric: H is, exactly). The loops count
    from 0 (``range(nv - a)``, not ``range(a, nv)``): numba then vectorises them."""
    nv = A_rb.shape[0]
    n = H.shape[0]
    for i in range(nv):  # the first nv rows: ε_a A, then zeros
        for j in range(nv - i):
            H[i, i + j] = ea * A_rb[i, i + j]
        for j in range(n - nv):
            H[i, nv + j] = 0.0
        g[i] = ea * nle[i] if paper else 0.0
    H[nv:] = 0.0
    g[nv:] = 0.0
    nz = np.empty(nv, dtype=np.int64)
    for r in range(Jt.shape[0]):
        cnt = 0
        for j in range(nv):  # the row's nonzero columns, without a branch
            nz[cnt] = j
            cnt += Jt[r, j] != 0.0
        w = wt[r]
        wr = w * rt[r]
        if cnt == nv:  # a dense row (the CoM's): contiguous
            for a in range(nv):
                x = w * Jt[r, a]
                for b in range(nv - a):
                    H[a, a + b] += x * Jt[r, a + b]
                g[a] -= wr * Jt[r, a]
            continue
        for a in range(cnt):
            ja = nz[a]
            x = w * Jt[r, ja]
            for b in range(cnt - a):
                jb = nz[a + b]
                H[ja, jb] += x * Jt[r, jb]
            g[ja] -= wr * Jt[r, ja]
    for i in range(nv):
        for j in range(i):
            H[i, j] = H[j, i]


@njit(cache=True)
def two_soles(H, g, K, Jc, k0, geo, prm, iprm, N2):  # pragma: no cover - compiled
    """The internal-force terms of two plane contacts, in closed form; False, with nothing
    added, if their centres coincide. The one implementation: both builds call it.

    The internal forces C_int leaves free are the squeeze along the axis u joining the
    centres (f₁ = u, f₂ = −u) and the twist about it (m₁ = u, m₂ = −u), each in its contact's
    axes: scaled by 1/√2 they are orthonormal and span null([Jc,bᵀ; C_int]), the generic
    path's SVD basis. ``N2`` (12, 2) receives them. w_int ‖(I − u uᵀ) m_i‖² per sole, then the
    tie-break w_tb ‖T τ(x)‖², T = N2ᵀ Jc,u (the sign dropped: only its span matters).
    ``iprm[0]`` = n_base; ``iprm[4:7]`` the start of each sole's moments in x and the second
    sole's offset in f; ``prm[2:4]`` = (w_int, w_tb)."""
    nb = iprm[0]
    na = Jc.shape[1] - nb
    axis = geo[1, 0] - geo[0, 0]
    nrm = np.sqrt(axis @ axis)
    if nrm <= COINCIDENT:
        return False
    axis = axis / nrm
    u0 = geo[0, 1:].T @ axis  # the axis in each contact's frame
    u1 = geo[1, 1:].T @ axis
    s0, s1, o1 = iprm[4], iprm[5], iprm[6]
    w = prm[2]
    if w > 0:  # w ‖P m‖², P = I − u uᵀ: the moments perpendicular to the axis
        for a in range(3):
            for c in range(3):
                e = 1.0 if a == c else 0.0
                H[s0 + a, s0 + c] += w * (e - u0[a] * u0[c])
                H[s1 + a, s1 + c] += w * (e - u1[a] * u1[c])
    wtb = prm[3]
    if wtb > 0:
        N2[:] = 0.0
        for a in range(3):
            N2[a, 0] = _SQRT_HALF * u0[a]
            N2[o1 + a, 0] = -_SQRT_HALF * u1[a]
            N2[3 + a, 1] = _SQRT_HALF * u0[a]
            N2[o1 + 3 + a, 1] = -_SQRT_HALF * u1[a]
        # T = N2ᵀ Jc,u (2, na)
        T = np.zeros((2, na))
        for a in range(3):
            for i in range(na):
                T[0, i] += _SQRT_HALF * (u0[a] * Jc[a, nb + i] - u1[a] * Jc[o1 + a, nb + i])
                T[1, i] += _SQRT_HALF * (u0[a] * Jc[3 + a, nb + i] - u1[a] * Jc[o1 + 3 + a, nb + i])
        tie_break(H, g, K, k0, T, wtb)
    return True


@njit(cache=True)
def tie_break(H, g, K, k0, T, wtb):  # pragma: no cover - compiled
    """H, g += the cost w_tb ‖T τ(x)‖², τ(x) = K x + k0, T (r, na): Tᵀτ = 0 is the optimality
    condition of min ‖τ‖² over the internal forces T's rows stand for. With R = √w_tb T K
    (r, n) and r₀ = √w_tb T k0: H += RᵀR, g += Rᵀr₀, by loops (r is 1-3: BLAS's calls and
    temporaries cost more than the arithmetic)."""
    r, na = T.shape
    n = K.shape[1]
    sw = np.sqrt(wtb)
    R = np.zeros((r, n))
    for a in range(r):
        r0 = 0.0
        for i in range(na):
            t = T[a, i]
            r0 += t * k0[i]
            for j in range(n):
                R[a, j] += t * K[i, j]
        r0 *= sw
        for j in range(n):
            R[a, j] *= sw
            g[j] += r0 * R[a, j]
    for i in range(n):  # H[i, j] and H[j, i] take the same products in the same order: H stays symmetric
        for a in range(r):
            x = R[a, i]
            for j in range(n):
                H[i, j] += x * R[a, j]


@njit(cache=True)
def internal_forces(H, g, K, Jc, k0, geo, mblk, prm, nb, Mst):  # pragma: no cover - compiled
    """The internal-force terms of any contact set (the paper's V.A choice, generalised); the
    one implementation: both builds call it.

    1. w_int ‖C_int f‖²: per contact, the projector P on the moments perpendicular to the
       axis from its centre to the centroid of the other contacts (``internal_force_rows``
       gives the same rows up to an orthonormal change of basis, hence the same C_intᵀC_int).
    2. The tie-break among the internal forces that remain free: with N2 a basis of
       {f : Jc,bᵀ f = 0, C_int f = 0} and T = ∂τ/∂f N2 = −Jc,uᵀ N2, the cost w_tb ‖Tᵀ τ(x)‖²
       (:func:`tie_break`): it picks the least-norm torque without biasing any task.

    ``geo[i]`` = (centre, rotation rows) of contact i; ``mblk[i]`` = (start of its moments in
    x, their count (0: none), the step of their axes among (x, y, z), whether it takes part
    in the choice); ``Mst`` (nb + Σ moments, m) receives [Jc,bᵀ; C_int]; k0 (na,) = τ(0)."""
    m = Jc.shape[0]
    nv = Jc.shape[1]
    n_c = geo.shape[0]
    axes = np.zeros((n_c, 3))
    va_axes(geo[:, 0], mblk[:, 3], axes)  # the V.A choice: each contact's axis
    w, wtb = prm[2], prm[3]
    # [Jc,bᵀ; C_int]: its null space is the internal forces the tie-break chooses among
    Mst[:] = 0.0
    for i in range(nb):
        for j in range(m):
            Mst[i, j] = Jc[j, i]
    r = nb
    for i in range(n_c):
        nm = mblk[i, 1]
        if nm == 0:
            continue
        s0, step = mblk[i, 0], mblk[i, 2]
        axis = axes[i].copy()  # a fresh (aligned) vector: BLAS's dot sums it in one order
        nrm2 = axis @ axis
        if nrm2 > COINCIDENT_SQ:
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
    N2 = null_space(Mst, RANK_TOL)  # (m, r): the internal forces left free
    if N2.shape[1] == 0:
        return
    Jcu = np.ascontiguousarray(Jc[:, nb:])
    T = np.ascontiguousarray((Jcu.T @ N2).T)  # (r, na), sign dropped: only its span matters
    tie_break(H, g, K, k0, T, wtb)


@njit(cache=True)
def assemble_equalities(A_rb, nle, Jc, drift, nd, Aeq, b):  # pragma: no cover - compiled
    """The equality rows of both builds, written into ``Aeq`` (>= nd + m rows, >= nv + m
    columns) and ``b``: the first ``nd`` rows of the dynamics A q̈ + nle = Sᵀτ + Jcᵀ f with τ
    eliminated, [A_d, −Jc,dᵀ] x = −nle_d (nd = n_base; all nv rows in the full form, whose τ
    columns the caller keeps), then the rigid contacts [Jc, 0] x = −drift. Columns beyond
    nv + m are not touched."""
    nv = A_rb.shape[0]
    m = Jc.shape[0]
    for j in range(nd):
        for i in range(nv):
            Aeq[j, i] = A_rb[j, i]
        for i in range(m):
            Aeq[j, nv + i] = -Jc[i, j]
        b[j] = -nle[j]
    for j in range(m):
        for i in range(nv):
            Aeq[nd + j, i] = Jc[j, i]
        for i in range(m):
            Aeq[nd + j, nv + i] = 0.0
        b[nd + j] = -drift[j]


@njit(cache=True)
def torque_map(A_rb, Jc, nb, K):  # pragma: no cover - compiled
    """The torque map of both builds: τ = K x + nle_u, K = [A_u, −Jc,uᵀ] (na, nv + m), the
    actuated rows of the dynamics solved for τ."""
    nv = A_rb.shape[0]
    m = Jc.shape[0]
    for i in range(nv - nb):
        for j in range(nv):
            K[i, j] = A_rb[nb + i, j]
        for j in range(m):
            K[i, nv + j] = -Jc[j, nb + i]


@njit(cache=True)
def torque_rows(C, K, r_tau):  # pragma: no cover - compiled
    """The torque rows of the inequalities, C[r_tau : r_tau + na] = K."""
    for i in range(K.shape[0]):
        for j in range(K.shape[1]):
            C[r_tau + i, j] = K[i, j]


@njit(cache=True)
def torque_bounds(tau_max, k0, lo, up):  # pragma: no cover - compiled
    """−τ_max <= K x + k0 <= τ_max as bounds on K x: lo = −τ_max − k0, up = τ_max − k0."""
    for i in range(tau_max.shape[0]):
        lo[i] = -tau_max[i] - k0[i]
        up[i] = tau_max[i] - k0[i]


@njit(cache=True)
def build_eliminated(A_rb, nle, Jc, drift, Jt, rt, wt, fidx, fw, fref, geo, mblk, tau_max, prm, iprm, N2, Mst,
                     C, lo, up, H, g, K, Aeq, perm, Z, x0, Hz, gz, Cz, lz, uz, n_red=-1):  # pragma: no cover - compiled
    """The eliminated QP of one step; returns a status (``OK``, or ``DEPENDENT_ROWS``: then
    nothing downstream of it is valid).

    Inputs: the rigid-body terms ``A_rb`` (nv, nv) and ``nle``; the stacked contact
    Jacobians ``Jc`` (m, nv) and drifts; the stacked task rows ``Jt`` (r, nv), their
    residuals ``rt`` = f* − J̇v and weights ``wt``; the contact-force tasks' components as
    indices of x ``fidx``, weights ``fw`` and targets ``fref``; for the internal-force
    choice, each contact's centre and rotation ``geo`` (n_c, 4, 3) and its moment block
    ``mblk`` (n_c, 4) (see :func:`internal_forces`), and their work arrays ``N2``, ``Mst``;
    ``prm`` = (ε_a, paper energy 0/1, w_int, w_tb, pivot tolerance); ``iprm`` = (n_base,
    first torque row of C, torque limits 0/1, internal-force mode, then for ``TWO_SOLES``
    the start of each contact's moments in x and the offset in f of the second contact).
    In/out: ``C``, ``lo``, ``up`` the layout's inequality rows (constant contact rows, f_z
    and joint-limit bounds written by the caller; the torque rows are written here).
    Out: ``Aeq`` the equality rows (factorised), H, g (n), K (na, n) the torque map
    τ = K x + nle_u, Z, x₀ and the reduced QP Hz, gz, Cz, lz, uz: of the first ``n_red`` rows
    of C only, where ``n_red`` >= 0 (the others are left as they were: a caller that leaves
    rows out of the solve reduces them only when it needs them, :func:`reduce_rows`; the
    torque rows of C are then not written either: :func:`torque_rows` before reducing them).
    """
    nv = A_rb.shape[0]
    m = Jc.shape[0]
    n = nv + m
    nb = iprm[0]
    na = nv - nb
    ne = nb + m
    # A_eq (ne, n): the base dynamics rows [A_b, −Jc,bᵀ] and the contact rows [Jc, 0]
    b = np.empty(ne)
    assemble_equalities(A_rb, nle, Jc, drift, nb, Aeq, b)
    k = n - ne
    Zb, x0b = np.empty((ne, k)), np.empty(ne)
    ipiv = np.empty(ne, dtype=np.int32)
    if not lu_reduce(Aeq, b, prm[4], ipiv, perm, Z, x0, Zb, x0b):
        return DEPENDENT_ROWS
    torque_map(A_rb, Jc, nb, K)  # τ = K x + nle_u
    k0 = nle[nb:]
    r_tau = iprm[1]
    if iprm[2]:
        if n_red < 0 or n_red > r_tau:  # rows left out are written where they are reduced
            torque_rows(C, K, r_tau)
        torque_bounds(tau_max, k0, lo[r_tau : r_tau + na], up[r_tau : r_tau + na])
    # costs: Σ w ‖J q̈ + J̇v − f*‖² + ε_a (q̈ᵀ A q̈ + 2 nleᵀ q̈)
    task_costs(Jt, rt, wt, prm[0], prm[1] != 0.0, A_rb, nle, H, g)
    for i in range(fidx.shape[0]):  # Σ w ‖f_sel − f_target‖²
        j = fidx[i]
        H[j, j] += fw[i]
        g[j] -= fw[i] * fref[i]
    mode = iprm[3]
    if mode == TWO_SOLES and not two_soles(H, g, K, Jc, k0, geo, prm, iprm, N2):
        mode = GENERIC  # coincident centres: the generic path, as the numpy build does
    if mode == GENERIC:
        internal_forces(H, g, K, Jc, k0, geo, mblk, prm, nb, Mst)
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
    nr = C.shape[0] if n_red < 0 else n_red
    Cx = np.empty(nr)
    # the contact rows (before the torque rows, sparse) over their nonzeros, the rest by BLAS
    ns = min(nr, r_tau) if iprm[2] else nr
    _times_z_sparse(C[:ns], perm, ne, Zb, x0b, Cz[:ns], Cx[:ns])
    if nr > ns:
        _times_z(C[ns:nr], perm, ne, Zb, x0b, Cz[ns:nr], Cx[ns:])
    for i in range(nr):
        lz[i] = lo[i] - Cx[i]
        uz[i] = up[i] - Cx[i]
    return OK


@njit(cache=True)
def reduce_rows(C, lo, up, Z, x0, Cz, lz, uz, r0, r1):  # pragma: no cover - compiled
    """Rows r0:r1 of the reduced inequalities, C Z and the bounds less C x₀, from the step's Z
    and x₀ (what :func:`build_eliminated` leaves out beyond ``n_red``)."""
    n, k = Z.shape
    for r in range(r0, r1):
        cx = 0.0
        for i in range(n):
            cx += C[r, i] * x0[i]
        for c in range(k):
            s = 0.0
            for i in range(n):
                s += C[r, i] * Z[i, c]
            Cz[r, c] = s
        lz[r] = lo[r] - cx
        uz[r] = up[r] - cx


def warm_up() -> None:
    """Compile (or load from numba's cache) :func:`build_eliminated` and the pieces plain
    Python calls too (the general build, ``EqualityElimination``) for the argument types
    they are passed, outside any control loop: a first call in the loop would take the
    compile time (seconds) as one step. The controller calls it at construction."""
    global _warm
    if _warm:
        return
    nv, m, n_in = 7, 6, 3
    n, ne = nv + m, 6 + m
    rng = np.random.default_rng(0)
    f = np.zeros
    prm = np.array([1e-7, 1.0, 0.0, 0.0, 1e-10])
    iprm = np.array([6, 0, 0, 0, 0, 0, 0], dtype=np.int64)
    geo, mblk = f((1, 4, 3)), f((1, 4), dtype=np.int64)
    A_rb, Jc = np.eye(nv), rng.standard_normal((m, nv))
    build_eliminated(A_rb, f(nv), Jc, f(m), f((1, nv)), f(1), f(1),
                     f(0, dtype=np.int64), f(0), f(0), geo, mblk, f(1), prm, iprm, f((m, 2)), f((6, m)),
                     f((n_in, n)), f(n_in), f(n_in), f((n, n)), f(n), f((1, n)), f((ne, n)), f(n, dtype=np.int64),
                     f((n, n - ne)), f(n), f((n - ne, n - ne)), f(n - ne), f((n_in, n - ne)), f(n_in), f(n_in), -1)
    # the pieces the general build calls from Python, with its types
    H, g, K = f((n, n)), f(n), f((1, n))
    assemble_equalities(A_rb, f(nv), Jc, f(m), 6, f((ne, n)), f(ne))
    torque_map(A_rb, Jc, 6, K)
    torque_rows(f((n_in + 1, n)), K, 0)
    torque_bounds(f(1), f(1), f(1), f(1))
    two_soles(H, g, K, Jc, f(1), f((2, 4, 3)), prm, iprm, f((m, 2)))
    internal_forces(H, g, K, Jc, f(1), geo, mblk, prm, 6, f((6, m)))
    lu_reduce(rng.standard_normal((ne, n)), f(ne), 1e-10, f(ne, dtype=np.int32), f(n, dtype=np.int64),
              f((n, n - ne)), f(n), f((ne, n - ne)), f(ne))
    _warm = True


_warm = False
