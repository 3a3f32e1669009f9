"""Compiled (numba) dense linear algebra for the compiled kernels: a Cholesky factor by loops and
the inverse from it, the inverse of a symmetric PSD matrix, an orthonormal basis of a left null
space, and the compiled twins of ``wbc.linalg``'s ``pinv`` and ``weighted_inverse`` (the same
cuts; tests/test_analytic_fast.py pins the analytic fast path that uses them equal to the
reference path that uses ``wbc.linalg``). Every function is compiled with error_model="numpy":
a division by zero gives inf/NaN, never a Python exception out of the control loop."""

from __future__ import annotations

import numpy as np
from numba import njit

from .linalg import CHOL_PIVOT_MARGIN, INERTIA_RCOND, TINY

#: the factor by which a compiled shortcut asks a spectrum to clear a cut (else the exact
#: decomposition decides): the bounds are exact inequalities, so any factor above 1 keeps the
#: reference's decision; 4 leaves room for the reference's own round-off (≈ k ε λmax)
RANK_MARGIN = 4.0

#: :func:`chol_qr`'s smallest ratio of the first factor's pivots (a bound on κ(Y) near its inverse):
#: far above ε^(1/2), where two Cholesky-QR passes are orthonormal to round-off
CHOLQR_PIVOT_RATIO = 1e-4


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def chol(M, L):  # pragma: no cover - compiled
    """Lower Cholesky factor L (n, n) of M (n, n) in place (upper part zeroed); returns
    (smallest, largest) pivot, the smallest 0 when M is not positive definite."""
    n = M.shape[0]
    dmin = np.inf
    dmax = 0.0
    for j in range(n):
        for i in range(j):
            L[i, j] = 0.0
        s = M[j, j]
        for p in range(j):
            s -= L[j, p] * L[j, p]
        if not s > 0.0:
            return 0.0, dmax
        d = np.sqrt(s)
        L[j, j] = d
        dmin = min(dmin, d)
        dmax = max(dmax, d)
        for i in range(j + 1, n):
            s = M[i, j]
            for p in range(j):
                s -= L[i, p] * L[j, p]
            L[i, j] = s / d
    return dmin, dmax


@njit(cache=True, error_model="numpy")
def tri_inverse(L):  # pragma: no cover - compiled
    """L⁻¹ (n, n), lower triangular, of a lower triangular L (n, n) with a nonzero diagonal: row by
    row, each row a combination of the rows above (contiguous access)."""
    n = L.shape[0]
    Li = np.zeros((n, n))
    for i in range(n):
        d = 1.0 / L[i, i]
        for p in range(i):
            a = L[i, p]
            for j in range(p + 1):
                Li[i, j] -= a * Li[p, j]
        for j in range(i):
            Li[i, j] *= d
        Li[i, i] = d
    return Li


@njit(cache=True, error_model="numpy")
def lower_gram(Li):  # pragma: no cover - compiled
    """Liᵀ Li (n, n), symmetric to the last bit, of a lower triangular Li (n, n): the lower triangle
    accumulated row by row of Li (half the products of a general matrix product), then mirrored."""
    n = Li.shape[0]
    M = np.zeros((n, n))
    for p in range(n):
        for i in range(p + 1):
            a = Li[p, i]
            for j in range(i + 1):
                M[i, j] += a * Li[p, j]
    for i in range(n):
        for j in range(i):
            M[j, i] = M[i, j]
    return M


@njit(cache=True, error_model="numpy")
def chol_inverse(L):  # pragma: no cover - compiled
    """M⁻¹ (n, n) from M's lower Cholesky factor L: (L⁻¹)ᵀ L⁻¹, symmetric."""
    return lower_gram(tri_inverse(L))


@njit(cache=True, error_model="numpy")
def tree_inverse(A, parent, sub_end):  # pragma: no cover - compiled
    """(ok, A⁻¹ (n, n)) of a joint-space inertia A (n, n) by its factor along the kinematic tree:
    A = Lᵀ L with L lower triangular and row k's entries on k's ancestors only (Featherstone's LTL
    factorisation, Rigid Body Dynamics Algorithms §6.5: no fill-in), L⁻¹ of the same pattern, and
    A⁻¹ = L⁻¹ L⁻ᵀ = Σ_c t_c t_cᵀ with t_c column c of L⁻¹, nonzero on c's subtree only.
    ``parent`` (n,): each row's parent row (-1 at a root; pinocchio's ``data.parents_fromRow``),
    ``sub_end`` (n,): one past the last row of each row's subtree (``k + data.nvSubtree_fromRow[k]``).

    ``ok`` False where a pivot is not positive or where A might be near-singular for a dense
    Cholesky's pivot test (``wbc.linalg.inertia_chol``): its squared pivots lie in [λmin, λmax],
    so 1/min(‖A⁻¹‖_F, ‖A⁻¹‖_∞) > INERTIA_RCOND · min(trace A, ‖A‖_∞) · RANK_MARGIN vouches for it."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for k in range(n):  # A's lower triangle along the tree
        i = k
        while i >= 0:
            L[k, i] = A[k, i]
            i = parent[i]
    for k in range(n - 1, -1, -1):  # leaves first
        if not L[k, k] > 0.0:
            return False, L
        a = np.sqrt(L[k, k])
        L[k, k] = a
        i = parent[k]
        while i >= 0:
            L[k, i] /= a
            i = parent[i]
        i = parent[k]
        while i >= 0:
            lki = L[k, i]
            j = i
            while j >= 0:
                L[i, j] -= lki * L[k, j]
                j = parent[j]
            i = parent[i]
    T = np.zeros((n, n))  # L⁻¹ transposed, T[c, a] = (L⁻¹)[a, c]: by rows a, ancestors first
    for a in range(n):
        inv = 1.0 / L[a, a]
        T[a, a] = inv
        p = parent[a]
        while p >= 0:
            lap = L[a, p]
            c = p
            while c >= 0:
                T[c, a] -= lap * T[c, p]
                c = parent[c]
            p = parent[p]
        c = parent[a]
        while c >= 0:
            T[c, a] *= inv
            c = parent[c]
    r0 = 0  # the leading chain whose subtrees are every row (a floating base): one product
    while r0 < n and sub_end[r0] == n:
        r0 += 1
    Tb = np.ascontiguousarray(T[:r0])
    Ainv = np.ascontiguousarray(Tb.T) @ Tb if r0 else np.zeros((n, n))
    for c in range(r0, n):  # the lower triangle of the other t_c t_cᵀ
        for a in range(c, sub_end[c]):
            v = T[c, a]
            for b in range(c, a + 1):
                Ainv[a, b] += v * T[c, b]
    for i in range(n):
        for j in range(i):
            Ainv[j, i] = Ainv[i, j]
    trace, a_inf, inv_sq, inv_inf = 0.0, 0.0, 0.0, 0.0
    for i in range(n):
        trace += A[i, i]
        ra, ri = 0.0, 0.0
        for j in range(n):
            ra += abs(A[i, j])
            ri += abs(Ainv[i, j])
            inv_sq += Ainv[i, j] * Ainv[i, j]
        a_inf = max(a_inf, ra)
        inv_inf = max(inv_inf, ri)
    low = 1.0 / max(min(np.sqrt(inv_sq), inv_inf), TINY)
    return bool(low > INERTIA_RCOND * min(trace, a_inf) * RANK_MARGIN), Ainv


@njit(cache=True, error_model="numpy")
def rows_matmul(J, M):  # pragma: no cover - compiled
    """J M (r, p) of J (r, n), M (n, p) by rows: each row of the product a combination of M's rows,
    J's zero entries skipped (a Jacobian's columns outside its joints' chains; M finite)."""
    r, n = J.shape
    p = M.shape[1]
    out = np.zeros((r, p))
    for i in range(r):
        for c in range(n):
            a = J[i, c]
            if a != 0.0:
                for j in range(p):
                    out[i, j] += a * M[c, j]
    return out


@njit(cache=True, error_model="numpy")
def sym_sub_product(S, A, B):  # pragma: no cover - compiled
    """S − Aᵀ B (n, n) of a symmetric S (n, n) and A, B (m, n) whose Aᵀ B is symmetric: the lower
    triangle by rows, mirrored (symmetric to the last bit)."""
    m, n = A.shape
    out = np.empty((n, n))
    for i in range(n):
        for j in range(i + 1):
            out[i, j] = S[i, j]
        for q in range(m):
            a = A[q, i]
            if a != 0.0:
                for j in range(i + 1):
                    out[i, j] -= a * B[q, j]
    for i in range(n):
        for j in range(i):
            out[j, i] = out[i, j]
    return out


@njit(cache=True, error_model="numpy")
def spd_inverse(M, rcond, scale):  # pragma: no cover - compiled
    """M⁺ (n, n) of a symmetric PSD M: by Cholesky when its pivots pass the test of
    ``wbc.linalg.spd_inverse_solve`` (with ``scale`` its ``ref``), else by an eigen-decomposition
    dropping eigenvalues at or below rcond · max(largest, scale)."""
    return spd_inverse_how(M, rcond, scale)[0]


@njit(cache=True, error_model="numpy")
def spd_inverse_how(M, rcond, scale):  # pragma: no cover - compiled
    """(:func:`spd_inverse`'s M⁺, how: 0 M⁻¹ by the Cholesky test (every eigenvalue kept), 1 by a
    clear rank deficiency (:func:`psd_pinv_clear`: the dropped eigenvalues at round-off), 2 by the
    eigen-decomposition)."""
    n = M.shape[0]
    L = np.empty((n, n))
    dmin, dmax = chol(M, L)
    if dmin > 0.0 and dmin * dmin > rcond * max(dmax * dmax, scale) * CHOL_PIVOT_MARGIN:
        return chol_inverse(L), 0
    ok, B = psd_pinv_clear(M, rcond, max(_diag_max(M), scale), max(psd_top_bound(M), scale))
    if ok:  # a clear rank deficiency (rows that depend on each other exactly)
        return B @ np.ascontiguousarray(B.T), 1
    w, V = np.linalg.eigh(M)
    thr = rcond * max(w.max(), scale, TINY)
    out = np.zeros((n, n))
    for j in range(n):
        if w[j] > thr:
            v = V[:, j]
            out += np.outer(v / w[j], v)
    return out, 2


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def reflect_rows(T, r0, r1, v, beta, j):  # pragma: no cover - compiled
    """Rows r0:r1 of T (n, m), each a vector, reflected in place: t −= beta (vᵀt) v, v (m,) zero
    before j (H = I − beta v vᵀ)."""
    m = T.shape[1]
    for c in range(r0, r1):
        w = 0.0
        for i in range(j, m):
            w += v[i] * T[c, i]
        w *= beta
        for i in range(j, m):
            T[c, i] -= w * v[i]


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def householder(A):  # pragma: no cover - compiled
    """Householder QR of A (m, n), m >= n, by loops: (R (n, n) upper triangular, V (n, m), beta
    (n,)) with A = H_0 ⋯ H_{n−1} [R; 0], H_j = I − beta_j v_j v_jᵀ, v_j = V[j] (zero before j);
    the complete Q's columns by :func:`q_columns`. R's diagonal may be of either sign. Works on
    Aᵀ (its columns contiguous)."""
    R, V, beta, _ = _householder(A, False)
    return R, V, beta


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def householder_pivoted(A):  # pragma: no cover - compiled
    """:func:`householder` with column pivoting (Golub & Van Loan, Matrix Computations, 5.4.1):
    (R, V, beta, piv) with A[:, piv] = H_0 ⋯ H_{n−1} [R; 0], each step's pivot the remaining
    column of largest norm, so |R[j, j]| does not grow with j and a rank-deficient A shows it in
    R's trailing block."""
    return _householder(A, True)


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def _householder(A, pivot):  # pragma: no cover - compiled
    """:func:`householder`, the columns pivoted where ``pivot``; (R, V, beta, piv)."""
    m, n = A.shape
    T = np.ascontiguousarray(A.T)  # (n, m)
    V = np.zeros((n, m))
    beta = np.zeros(n)
    piv = np.arange(n)
    for j in range(n):
        if pivot:  # the remaining column of largest norm (below row j) to position j
            best, arg = -1.0, j
            for c in range(j, n):
                s = 0.0
                for i in range(j, m):
                    s += T[c, i] * T[c, i]
                if s > best:
                    best, arg = s, c
            if arg != j:
                for i in range(m):
                    T[j, i], T[arg, i] = T[arg, i], T[j, i]
                piv[j], piv[arg] = piv[arg], piv[j]
        x0 = T[j, j]
        nrm2 = 0.0
        for i in range(j, m):
            nrm2 += T[j, i] * T[j, i]
        if nrm2 == 0.0:  # a zero column: H_j = I, R[j, j] = 0
            continue
        nrm = np.sqrt(nrm2)
        alpha = -nrm if x0 >= 0.0 else nrm
        v = V[j]
        v[j] = x0 - alpha
        for i in range(j + 1, m):
            v[i] = T[j, i]
        beta[j] = 1.0 / (nrm * (nrm + abs(x0)))  # 2 / vᵀv
        T[j, j] = alpha
        for i in range(j + 1, m):
            T[j, i] = 0.0
        reflect_rows(T, j + 1, n, v, beta[j], j)  # the columns to the right
    R = np.zeros((n, n))
    for i in range(n):
        for c in range(i, n):
            R[i, c] = T[c, i]
    return R, V, beta, piv


@njit(cache=True, error_model="numpy")
def q_columns(V, beta, c0, c1):  # pragma: no cover - compiled
    """Columns c0:c1 (m, c1 − c0) of the complete orthogonal Q = H_0 ⋯ H_{n−1} of
    :func:`householder`'s reflectors V (n, m), beta (n,)."""
    n, m = V.shape
    Qt = np.zeros((c1 - c0, m))  # Qᵀ's rows: Q's columns, contiguous
    for c in range(c1 - c0):
        Qt[c, c0 + c] = 1.0
    for j in range(n - 1, -1, -1):
        if beta[j] == 0.0:
            continue
        reflect_rows(Qt, 0, c1 - c0, V[j], beta[j], j)
    return np.ascontiguousarray(Qt.T)


@njit(cache=True, error_model="numpy")
def chol_qr(Y):  # pragma: no cover - compiled
    """(ok, Q (m, n)): an orthonormal basis of range(Y), Y (m, n) with m >= n, by two Cholesky-QR
    passes (Q₁ = Y L⁻ᵀ with L the Cholesky factor of YᵀY, then the same on Q₁: orthonormal to
    round-off for κ(Y) well below ε^(-1/2)). ``ok`` False unless the first factor's pivots (|R|'s
    diagonal of Y = Q R) are within ``CHOLQR_PIVOT_RATIO`` of each other, which keeps κ(Y) there:
    the caller then takes a Householder QR."""
    n = Y.shape[1]
    Q = Y
    L = np.empty((n, n))
    for pass_ in range(2):
        G = rows_matmul(np.ascontiguousarray(Q.T), Q)
        dmin, dmax = chol(G, L)
        if not (dmin > 0.0 and (pass_ or dmin > CHOLQR_PIVOT_RATIO * dmax)):
            return False, Y
        Q = rows_matmul(Q, np.ascontiguousarray(tri_inverse(L).T))
    return True, Q


@njit(cache=True, error_model="numpy")
def diag_ratio_ok(R, tol):  # pragma: no cover - compiled
    """Whether every |R[i, i]| of the square R is above tol · max |R[i, i]| (a clear full rank)."""
    rmax, rmin = 0.0, np.inf
    for i in range(R.shape[0]):
        rmax = max(rmax, abs(R[i, i]))
        rmin = min(rmin, abs(R[i, i]))
    return rmin > tol * max(rmax, TINY)


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def upper_inverse(R):  # pragma: no cover - compiled
    """R⁻¹ (p, p) of an upper triangular R (p, p), row by row from the last: row i is
    (e_i − Σ_{q>i} R[i, q] row q) / R[i, i], each a contiguous update (inf/NaN where R[i, i] = 0)."""
    p = R.shape[0]
    Ri = np.zeros((p, p))
    for i in range(p - 1, -1, -1):
        row = Ri[i]
        row[i] = 1.0
        for q in range(i + 1, p):
            a = R[i, q]
            if a != 0.0:
                for j in range(q, p):
                    row[j] -= a * Ri[q, j]
        d = 1.0 / R[i, i]
        for j in range(i, p):
            row[j] *= d
    return Ri


@njit(cache=True, error_model="numpy")
def left_null(B):  # pragma: no cover - compiled
    """An orthonormal basis (m, m − rank) of null(Bᵀ), B (m, n). Where B has full column rank
    (rank n < m, clearly: its R's diagonal within 1e-6 of its largest), the last m − n columns of
    the complete Q of a Householder QR of B; else the left singular vectors past the numerical
    rank (singular values above 1e-12 of the largest). Where n >= m and a QR of Bᵀ says B has
    rank m clearly: none (m, 0)."""
    m, n = B.shape
    if n < m:
        R, V, beta = householder(B)
        if diag_ratio_ok(R, 1e-6):  # Q's first n columns span range(B)
            return q_columns(V, beta, n, m)
    elif diag_ratio_ok(householder(np.ascontiguousarray(B.T))[0][:m, :m], 1e-6):
        return np.zeros((m, 0))  # rank m (clearly): null(Bᵀ) = {0}
    U, s, _ = np.linalg.svd(B)
    rank = 0
    for v in s:
        if v > 1e-12 * max(s[0], TINY):
            rank += 1
    return np.ascontiguousarray(U[:, rank:])


@njit(cache=True, error_model="numpy")
def null_space(M, rtol):  # pragma: no cover - compiled
    """An orthonormal basis (n, n − rank) of null(M), M (p, n), its rank the number of singular
    values above rtol · the largest (as an SVD counts them).

    Where p < n, by a column-pivoted Householder QR of Mᵀ = Q [R; 0] Πᵀ
    (:func:`householder_pivoted`): r the leading pivots above rtol |R[0, 0]|, it is the SVD's rank
    where bounds on the singular values say so clearly (RANK_MARGIN either side of the cut, which
    lies between rtol |R[0, 0]| and rtol ‖R‖_F): σ_r >= 1/‖R₁₁⁻¹‖_F and σ_{r+1} <= ‖R₂₂‖_F, and the
    dropped block is at round-off (‖R₂₂‖_F <= ROUNDOFF_NULL n ε ‖R‖_F: an exact dependency, as the
    rows of a projector); the basis is then Q's columns r..n, which spans null(M) to within
    ‖R₂₂‖_F / σ_r (a caller that uses only its span, N Nᵀ, gets the SVD's result to rounding). Else
    (a small singular value that is not round-off, and where p >= n or p = 0) the right singular
    vectors past the rank."""
    p, n = M.shape
    if 0 < p < n:
        R, V, beta, _ = householder_pivoted(np.ascontiguousarray(M.T))
        big, top = abs(R[0, 0]), np.sqrt(np.sum(R * R))  # big <= σ_max <= top
        r = 0
        while r < p and abs(R[r, r]) > rtol * big:
            r += 1
        tail = np.sqrt(np.sum(R[r:, r:] ** 2))
        low = 1.0 / max(np.sqrt(np.sum(upper_inverse(R[:r, :r]) ** 2)), TINY) if r else np.inf
        roundoff = ROUNDOFF_NULL * n * 2.220446049250313e-16 * top
        if (r and np.isfinite(low) and low > RANK_MARGIN * rtol * top and RANK_MARGIN * tail < rtol * big
                and tail <= roundoff):
            return q_columns(V, beta, r, n)
    if p == 0:
        return np.eye(n)
    _, sv, Vt = np.linalg.svd(M)
    rank = 0
    for v in sv:
        if v > rtol * max(sv[0], 1e-300):
            rank += 1
    return np.ascontiguousarray(Vt[rank:].T)


@njit(cache=True, error_model="numpy")
def qr_pinv(M, rcond, ref):  # pragma: no cover - compiled
    """(ok, M⁺ (n, m)) of M (m, n) by a Householder QR of M or Mᵀ (the taller), where every
    singular value is clearly above the cut rcond · (ref, or the largest if ref < 0): σ_min >=
    1/‖R⁻¹‖_F above RANK_MARGIN times the cut at σ_max <= ‖R‖_F. ``ok`` False otherwise."""
    tall = M.shape[0] >= M.shape[1]
    B = M.copy() if tall else np.ascontiguousarray(M.T)
    R, V, beta = householder(B)
    Ri = upper_inverse(R)
    low = 1.0 / max(np.sqrt(np.sum(Ri * Ri)), TINY)
    top = np.sqrt(np.sum(R * R)) if ref < 0 else ref
    if not (np.isfinite(low) and low > RANK_MARGIN * rcond * max(top, TINY)):
        return False, np.zeros((M.shape[1], M.shape[0]))
    Q = q_columns(V, beta, 0, R.shape[0])  # B = Q R
    if tall:
        return True, Ri @ np.ascontiguousarray(Q.T)  # M⁺ = R⁻¹ Qᵀ
    return True, Q @ np.ascontiguousarray(Ri.T)  # M = Rᵀ Qᵀ: M⁺ = Q R⁻ᵀ


@njit(cache=True, error_model="numpy")
def pinv(M, rcond, ref):  # pragma: no cover - compiled
    """``wbc.linalg.pinv``: the pseudo-inverse (n, m) of M (m, n), singular values at or below
    rcond · (ref, or the largest if ref < 0) dropped: by a QR where every singular value is clearly
    kept (:func:`qr_pinv`), else by an SVD."""
    if M.shape[0] == 0 or M.shape[1] == 0:
        return np.zeros((M.shape[1], M.shape[0]))
    ok, P = qr_pinv(M, rcond, ref)  # every singular value kept, clearly: M⁺ by a QR
    if ok:
        return P
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    top = s[0] if ref < 0 else ref
    keep = np.flatnonzero(s > rcond * max(top, TINY))
    Vs = np.ascontiguousarray(Vt[keep].T)  # (n, kept) / s
    for c in range(keep.shape[0]):
        Vs[:, c] /= s[keep[c]]
    return Vs @ np.ascontiguousarray(U[:, keep].T)


@njit(cache=True, error_model="numpy")
def pinv_between(M, rcond, ref_lo, ref_hi):  # pragma: no cover - compiled
    """(ok, M⁺ (n, m)) of M (m, n), singular values at or below rcond · ref dropped, for a reference
    ref known only to lie in [ref_lo, ref_hi]: by one SVD of M, ``ok`` where every singular value
    is clear of [rcond · ref_lo, rcond · ref_hi] by RANK_MARGIN (then the cut at the exact ref keeps
    the same ones); else the caller cuts at the exact ref (:func:`pinv`)."""
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    lo, hi = rcond * max(ref_lo, TINY), rcond * max(ref_hi, TINY)
    n_keep = 0
    for v in s:
        if v > hi * RANK_MARGIN:
            n_keep += 1
        elif not v * RANK_MARGIN < lo:
            return False, np.zeros((M.shape[1], M.shape[0]))
    Vs = np.ascontiguousarray(Vt[:n_keep].T)  # (n, kept) / s; s is sorted, the kept ones first
    for c in range(n_keep):
        Vs[:, c] /= s[c]
    return True, Vs @ np.ascontiguousarray(U[:, :n_keep].T)


@njit(cache=True, error_model="numpy")
def _diag_max(G):  # pragma: no cover - compiled
    """max_i G[i, i] of a symmetric PSD G (r, r): a lower bound of its largest eigenvalue."""
    top = 0.0
    for i in range(G.shape[0]):
        top = max(top, G[i, i])
    return top


@njit(cache=True, error_model="numpy")
def psd_top_bound(G):  # pragma: no cover - compiled
    """min(trace, ‖G‖_∞) of a symmetric PSD G (r, r): an upper bound of its largest eigenvalue."""
    trace, top = 0.0, 0.0
    for i in range(G.shape[0]):
        trace += G[i, i]
        top = max(top, np.sum(np.abs(G[i])))
    return min(trace, top)


@njit(cache=True, error_model="numpy")
def _weighted(X, Minv, rcond, ref, G0):  # pragma: no cover - compiled
    """:func:`weighted_inverse`, with the reference ``ref`` the largest eigenvalue of G0 (r0, r0)
    where G0 is not empty (computed only where the Cholesky shortcut does not decide)."""
    MX = Minv @ np.ascontiguousarray(X.T)
    if MX.shape[1] == 0:
        return MX
    G = X @ MX
    G = 0.5 * (G + G.T)
    r = G.shape[0]
    Lg = np.empty((r, r))
    if chol(G, Lg)[0] > 0.0:  # every eigenvalue clearly kept: (X M⁻¹ Xᵀ)⁻¹ by its Cholesky factor
        Gi = chol_inverse(Lg)
        inv_inf = 0.0
        for i in range(r):
            inv_inf = max(inv_inf, np.sum(np.abs(Gi[i])))
        low = 1.0 / max(min(np.sqrt(np.sum(Gi * Gi)), inv_inf), TINY)  # <= the smallest eigenvalue
        top = psd_top_bound(G0 if G0.shape[0] else G) if (G0.shape[0] or ref < 0) else ref  # >= the cut's reference
        if np.isfinite(low) and low > RANK_MARGIN * rcond * max(top, TINY):
            return MX @ Gi
    if G0.shape[0]:
        t_lo, t_hi = _diag_max(G0), psd_top_bound(G0)
    elif ref < 0:
        t_lo, t_hi = _diag_max(G), psd_top_bound(G)
    else:
        t_lo = t_hi = ref
    ok, B = psd_pinv_clear(G, rcond, t_lo, t_hi)
    if ok:  # a clear rank deficiency: (X M⁻¹ Xᵀ)⁺ = B Bᵀ
        return (MX @ B) @ np.ascontiguousarray(B.T)
    if G0.shape[0]:
        ref = np.linalg.eigvalsh(G0)[-1]
    w, V = np.linalg.eigh(G)
    top = w[-1] if ref < 0 else ref
    keep = np.flatnonzero(w > rcond * max(top, TINY))
    Vk = np.ascontiguousarray(V[:, keep])  # (r, kept)
    MV = MX @ Vk
    for c in range(keep.shape[0]):
        MV[:, c] /= w[keep[c]]
    return MV @ np.ascontiguousarray(Vk.T)


@njit(cache=True, error_model="numpy")
def weighted_inverse(X, Minv, rcond, ref):  # pragma: no cover - compiled
    """``wbc.linalg.weighted_inverse``: X# = M⁻¹ Xᵀ (X M⁻¹ Xᵀ)⁺ (k, r) (29), eigenvalues at or below
    rcond · (ref, or the largest if ref < 0) dropped: by a Cholesky of X M⁻¹ Xᵀ where every
    eigenvalue is clearly kept (its smallest >= 1/min(‖G⁻¹‖_F, ‖G⁻¹‖_∞) above RANK_MARGIN times
    the cut at the largest <= :func:`psd_top_bound`), else by an eigen-decomposition."""
    return _weighted(X, Minv, rcond, ref, np.zeros((0, 0)))


@njit(cache=True, error_model="numpy")
def weighted_inverse_top(X, Minv, rcond, G0):  # pragma: no cover - compiled
    """:func:`weighted_inverse` with ref the largest eigenvalue of G0 (r0, r0) (``wbc.linalg.top_eig``'s
    X0 M⁻¹ X0ᵀ of an unprojected X0), bounded by :func:`psd_top_bound` for the Cholesky shortcut
    and computed (eigvalsh) only where the shortcut does not decide."""
    return _weighted(X, Minv, rcond, -1.0, G0)


#: the largest norm of the Schur complement that :func:`psd_pinv_clear` drops, over n ε times
#: the reference's lower bound: a rounding-level remainder (an exact dependency between rows), so
#: that dropping it moves M⁺ no more than the eigen-decomposition's own round-off does
ROUNDOFF_NULL = 64.0


@njit(cache=True, error_model="numpy")
def pivoted_chol(M, stop):  # pragma: no cover - compiled
    """Diagonally pivoted Cholesky of a symmetric PSD M (n, n): (L (n, r), ‖E‖_F), M = L Lᵀ + E with
    E the Schur complement left, stopping where every diagonal of E is at or below ``stop`` (L's rows
    in M's order, its columns in pivot order). The Schur complement is kept permuted to the trailing
    block, updated whole (contiguous rows)."""
    n = M.shape[0]
    S = M.copy()
    L = np.zeros((n, n))
    perm = np.arange(n)
    r = 0
    while r < n:
        p, top = -1, stop
        for i in range(r, n):
            if S[i, i] > top:
                p, top = i, S[i, i]
        if p < 0:
            break
        if p != r:  # the pivot's row and column to position r
            for c in range(n):
                S[r, c], S[p, c] = S[p, c], S[r, c]
            for c in range(n):
                S[c, r], S[c, p] = S[c, p], S[c, r]
            for c in range(r):
                L[r, c], L[p, c] = L[p, c], L[r, c]
            perm[r], perm[p] = perm[p], perm[r]
        d = np.sqrt(top)
        L[r, r] = d
        for i in range(r + 1, n):
            L[i, r] = S[i, r] / d
        for i in range(r + 1, n):
            a = L[i, r]
            for c in range(r + 1, n):
                S[i, c] -= a * L[c, r]
        r += 1
    rest = 0.0  # ‖E‖_F >= ‖E‖₂ (round-off may leave E indefinite)
    for i in range(r, n):
        for c in range(r, n):
            rest += S[i, c] * S[i, c]
    out = np.empty((n, r))
    for i in range(n):
        for c in range(r):
            out[perm[i], c] = L[i, c]
    return out, np.sqrt(rest)


@njit(cache=True, error_model="numpy")
def psd_pinv_clear(M, rcond, t_lo, t_hi):  # pragma: no cover - compiled
    """(ok, B (n, r)) with M⁺ = B Bᵀ, the pseudo-inverse of a symmetric PSD M (n, n) that drops its
    eigenvalues at or below rcond · t, where t (the cut's reference) is known to lie in
    [t_lo, t_hi], without an eigen-decomposition, where the split is clear: a pivoted Cholesky
    M = L Lᵀ + E (:func:`pivoted_chol`) whose remainder E is at round-off (trace E <=
    ROUNDOFF_NULL n ε t_lo, so below the cut, every dropped eigenvalue <= ‖E‖ by Weyl) and whose
    kept part has every eigenvalue (>= λ_min(LᵀL) >= 1/min(‖(LᵀL)⁻¹‖_F, ‖(LᵀL)⁻¹‖_∞)) above
    RANK_MARGIN times the cut at t_hi. Then (L Lᵀ)⁺ = L (LᵀL)⁻² Lᵀ = B Bᵀ, B = L (LᵀL)⁻¹, and the
    eigenvalues kept are the reference's. ``ok`` False otherwise (the caller takes the
    eigen-decomposition)."""
    n = M.shape[0]
    floor = ROUNDOFF_NULL * n * 2.220446049250313e-16 * max(t_lo, TINY)
    if not floor * RANK_MARGIN < rcond * t_lo:  # a cut at round-off: only the eigenvalues tell
        return False, np.zeros((n, 0))
    L, rest = pivoted_chol(M, floor / n)
    r = L.shape[1]
    if rest > floor or r == 0:
        return False, L
    C = np.ascontiguousarray(L.T) @ L
    Lc = np.empty((r, r))
    if not chol(C, Lc)[0] > 0.0:
        return False, L
    Ci = chol_inverse(Lc)
    inv_inf = 0.0
    for i in range(r):
        inv_inf = max(inv_inf, np.sum(np.abs(Ci[i])))
    low = 1.0 / max(min(np.sqrt(np.sum(Ci * Ci)), inv_inf), TINY)
    if not (np.isfinite(low) and low > RANK_MARGIN * rcond * max(t_hi, TINY)):
        return False, L
    return True, L @ Ci
