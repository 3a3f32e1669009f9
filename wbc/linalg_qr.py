"""Compiled (numba) dense linear algebra for the compiled kernels, the Householder family: a QR by
loops (with column pivoting where a rank must show), the complete Q's columns, two Cholesky-QR
passes, the inverse of a triangular factor, orthonormal bases of null spaces, and the compiled
twin of ``wbc.linalg``'s ``pinv`` (the same cuts). A QR shortcut is taken only where exact bounds
show no singular value near the cut, else the SVD decides. The Cholesky family is
``wbc.linalg_compiled``. Every function is compiled with error_model="numpy": a division by
zero gives inf/NaN, never a Python exception out of the control loop."""

from __future__ import annotations

import numpy as np
from numba import njit

from .linalg import TINY
from .linalg_compiled import RANK_MARGIN, ROUNDOFF_NULL, chol, fro_norm, rows_matmul, tri_inverse

#: :func:`chol_qr`'s smallest ratio of the first factor's pivots (a bound on κ(Y) near its inverse):
#: far above ε^(1/2), where two Cholesky-QR passes are orthonormal to round-off
CHOLQR_PIVOT_RATIO = 1e-4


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
        big, top = abs(R[0, 0]), fro_norm(R)  # big <= σ_max <= top
        r = 0
        while r < p and abs(R[r, r]) > rtol * big:
            r += 1
        tail = fro_norm(R[r:, r:])
        low = 1.0 / max(fro_norm(upper_inverse(R[:r, :r])), TINY) if r else np.inf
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
    if not _clearly_kept(Ri, rcond, fro_norm(R) if ref < 0 else ref):
        return False, np.zeros((M.shape[1], M.shape[0]))
    Q = q_columns(V, beta, 0, R.shape[0])  # B = Q R
    if tall:
        return True, Ri @ np.ascontiguousarray(Q.T)  # M⁺ = R⁻¹ Qᵀ
    return True, Q @ np.ascontiguousarray(Ri.T)  # M = Rᵀ Qᵀ: M⁺ = Q R⁻ᵀ


@njit(cache=True, error_model="numpy")
def _clearly_kept(Ri, rcond, top):  # pragma: no cover - compiled
    """Whether every singular value of a QR's R (its inverse ``Ri``) clearly clears the cut at rcond ·
    ``top`` (an upper bound of the largest, e.g. ‖R‖_F): σ_min >= 1/‖R⁻¹‖_F above RANK_MARGIN times it."""
    low = 1.0 / max(fro_norm(Ri), TINY)
    return np.isfinite(low) and low > RANK_MARGIN * rcond * max(top, TINY)


@njit(cache=True, error_model="numpy")
def qr_least_squares(M, b):  # pragma: no cover - compiled
    """(R (n, n), R⁻¹, x (n,)) of a tall M (m, n), m >= n, by a Householder QR M = Q [R; 0]:
    x = R⁻¹ (Qᵀ b)[:n], Qᵀ b by the reflectors (Q itself is not formed); x = M⁺ b where M has full
    column rank, which the caller judges from R and R⁻¹."""
    R, V, beta = householder(M)
    n = R.shape[0]
    qtb = b.copy().reshape((1, b.shape[0]))  # Qᵀ b = H_{n−1} ⋯ H_0 b
    for j in range(n):
        if beta[j] != 0.0:
            reflect_rows(qtb, 0, 1, V[j], beta[j], j)
    Ri = upper_inverse(R)
    return R, Ri, Ri @ qtb[0, :n]


@njit(cache=True, error_model="numpy")
def qr_lstsq(M, b, rcond):  # pragma: no cover - compiled
    """(ok, x (n,)): M⁺ b for a tall M (m, n), m >= n, of full column rank (:func:`qr_least_squares`),
    where :func:`qr_pinv`'s test (the cut at rcond · the largest singular value) finds every
    singular value clearly kept; then also M⁺ M = I (to round-off: nothing is left to a lower
    priority). ``ok`` False otherwise (or M not tall)."""
    m, n = M.shape
    if m < n or n == 0:
        return False, np.zeros(n)
    R, Ri, x = qr_least_squares(M, b)
    if not _clearly_kept(Ri, rcond, fro_norm(R)):
        return False, np.zeros(n)
    return True, x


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
