"""Compiled (numba) dense linear algebra for the compiled kernels, the Cholesky family: a Cholesky
factor by loops and the inverse from it, A⁻¹ along the kinematic tree, row products that skip
structural zeros, the inverse of a symmetric PSD matrix (a pivoted Cholesky where rows depend on
each other) and the compiled twin of ``wbc.linalg``'s ``weighted_inverse`` (the same cuts;
tests/test_analytic_fast.py pins the analytic fast path that uses them equal to the reference
path that uses ``wbc.linalg``). The Householder family (QR, null spaces, ``pinv``) is
``wbc.linalg_qr``. Every function is compiled with error_model="numpy": a division by zero gives
inf/NaN, never a Python exception out of the control loop."""

from __future__ import annotations

import numpy as np
from numba import njit

from .linalg import CHOL_PIVOT_MARGIN, INERTIA_RCOND, TINY

#: the factor by which a compiled shortcut asks a spectrum to clear a cut (else the exact
#: decomposition decides): the bounds are exact inequalities, so any factor above 1 keeps the
#: reference's decision; 4 leaves room for the reference's own round-off (≈ k ε λmax)
RANK_MARGIN = 4.0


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
def lower_solve_inplace(L, x):  # pragma: no cover - compiled
    """x ← L⁻¹ x in place (x (n,) contiguous) by forward substitution, L the lower triangle (its
    diagonal included) of the leading (n, n) block of a 2-D array."""
    for i in range(x.shape[0]):
        s = x[i]
        for p in range(i):
            s -= L[i, p] * x[p]
        x[i] = s / L[i, i]


@njit(cache=True, error_model="numpy")
def lower_solve_rows(L, B):  # pragma: no cover - compiled
    """B ← L⁻¹ B in place (B (n, p)) by forward substitution along B's rows (each a contiguous
    update of p right-hand sides), L the lower triangle (its diagonal included) of the leading
    (n, n) block of a 2-D array."""
    n, p = B.shape
    for i in range(n):
        for q in range(i):
            a = L[i, q]
            for c in range(p):
                B[i, c] -= a * B[q, c]
        d = 1.0 / L[i, i]
        for c in range(p):
            B[i, c] *= d


@njit(cache=True, error_model="numpy")
def lower_t_solve_rows(L, B):  # pragma: no cover - compiled
    """B ← L⁻ᵀ B in place (B (n, p)) by back substitution along B's rows, L as in
    :func:`lower_solve_rows` (Lᵀ's row i is L's column i)."""
    n, p = B.shape
    for i in range(n - 1, -1, -1):
        for q in range(i + 1, n):
            a = L[q, i]
            for c in range(p):
                B[i, c] -= a * B[q, c]
        d = 1.0 / L[i, i]
        for c in range(p):
            B[i, c] *= d


@njit(cache=True, error_model="numpy")
def unit_upper_solve_inplace(U, X):  # pragma: no cover - compiled
    """X ← U⁻¹ X in place (X (n, p)) by back substitution along X's rows, U the unit upper triangle
    (its diagonal taken as 1, never read) of the leading (n, n) block of a 2-D array."""
    n, p = X.shape
    for i in range(n - 1, -1, -1):
        for j in range(n - i - 1):
            a = U[i, i + 1 + j]
            for c in range(p):
                X[i, c] -= a * X[i + 1 + j, c]


@njit(cache=True, error_model="numpy")
def chol_solve_inplace(L, x):  # pragma: no cover - compiled
    """x ← M⁻¹ x in place (x (n,) contiguous), M = L Lᵀ by its lower Cholesky factor L (n, n):
    a forward and a backward substitution."""
    n = L.shape[0]
    lower_solve_inplace(L, x)
    for i in range(n - 1, -1, -1):
        s = x[i]
        for p in range(i + 1, n):
            s -= L[p, i] * x[p]
        x[i] = s / L[i, i]


@njit(cache=True, error_model="numpy")
def solve_small(A, b, x):  # pragma: no cover - compiled
    """x (n,) solving A x = b for a small square A (n, n) by Gaussian elimination with partial
    pivoting on a copy (no LAPACK call: numba's ``np.linalg.solve`` costs microseconds of copies
    and checks at n = 6); False (x untouched) where a pivot is exactly zero."""
    n = A.shape[0]
    M = np.empty((n, n + 1))
    for i in range(n):
        for j in range(n):
            M[i, j] = A[i, j]
        M[i, n] = b[i]
    for c in range(n):
        p = c
        for i in range(c + 1, n):
            if abs(M[i, c]) > abs(M[p, c]):
                p = i
        if M[p, c] == 0.0:
            return False
        if p != c:
            for j in range(c, n + 1):
                M[c, j], M[p, j] = M[p, j], M[c, j]
        for i in range(c + 1, n):
            f = M[i, c] / M[c, c]
            if f != 0.0:
                for j in range(c + 1, n + 1):
                    M[i, j] -= f * M[c, j]
    for i in range(n - 1, -1, -1):
        s = M[i, n]
        for j in range(i + 1, n):
            s -= M[i, j] * x[j]
        x[i] = s / M[i, i]
    return True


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
    # λmin(A) >= 1/λmax(A⁻¹) >= inv_eig_low(A⁻¹), λmax(A) <= psd_top_bound(A) = min(trace A, ‖A‖_∞)
    return bool(inv_eig_low(Ainv) > INERTIA_RCOND * psd_top_bound(A) * RANK_MARGIN), Ainv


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
    """(M⁺ (n, n), how) of a symmetric PSD M: by Cholesky when its pivots pass the test of
    ``wbc.linalg.spd_inverse_solve`` (with ``scale`` its ``ref``; how 0: M⁻¹, every eigenvalue
    kept), by a clear rank deficiency (:func:`psd_pinv_clear`, the dropped eigenvalues at
    round-off; how 1), else by an eigen-decomposition dropping eigenvalues at or below
    rcond · max(largest, scale) (how 2)."""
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


@njit(cache=True, error_model="numpy")
def _diag_max(G):  # pragma: no cover - compiled
    """max_i G[i, i] of a symmetric PSD G (r, r): a lower bound of its largest eigenvalue."""
    top = 0.0
    for i in range(G.shape[0]):
        top = max(top, G[i, i])
    return top


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def fro_norm(X):  # pragma: no cover - compiled
    """‖X‖_F of a 2-D X, the squares summed in any order, without a temporary (the compiled
    kernels' bounds and gates: a rounding of them cannot move a decision past its margin)."""
    s = 0.0
    for i in range(X.shape[0]):
        for j in range(X.shape[1]):
            s += X[i, j] * X[i, j]
    return np.sqrt(s)


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def psd_top_bound(G):  # pragma: no cover - compiled
    """min(trace, ‖G‖_∞) of a symmetric PSD G (r, r): an upper bound of its largest eigenvalue (the
    sums in any order, without temporaries)."""
    trace, top = 0.0, 0.0
    for i in range(G.shape[0]):
        trace += G[i, i]
        row = 0.0
        for j in range(G.shape[1]):
            row += abs(G[i, j])
        top = max(top, row)
    return min(trace, top)


@njit(cache=True, error_model="numpy", fastmath={"reassoc"})
def inv_eig_low(B):  # pragma: no cover - compiled
    """1/min(‖B‖_F, ‖B‖_∞) of a symmetric B (n, n): both norms bound B's largest eigenvalue, so this
    is a lower bound of the smallest eigenvalue of B⁻¹ (of B⁺'s nonzero ones); 1/TINY for B = 0
    (the sums in any order, without temporaries)."""
    b_inf, sq = 0.0, 0.0
    for i in range(B.shape[0]):
        row = 0.0
        for j in range(B.shape[1]):
            row += abs(B[i, j])
            sq += B[i, j] * B[i, j]
        b_inf = max(b_inf, row)
    return 1.0 / max(min(np.sqrt(sq), b_inf), TINY)


@njit(cache=True, error_model="numpy")
def gram_pinv(G, rcond, ref, G0):  # pragma: no cover - compiled
    """G⁺ (r, r) of a symmetric PSD G (r, r) (a weighted Gram X M⁻¹ Xᵀ), eigenvalues at or below
    rcond · (ref, or the largest eigenvalue of G0 (r0, r0) where G0 is not empty, or G's own
    largest if ref < 0) dropped: G⁻¹ by its Cholesky factor where every eigenvalue is clearly kept
    (its smallest >= 1/min(‖G⁻¹‖_F, ‖G⁻¹‖_∞) above RANK_MARGIN times the cut at the largest <=
    :func:`psd_top_bound`), else B Bᵀ where the rank deficiency is clear (:func:`psd_pinv_clear`),
    else by an eigen-decomposition (G0's top computed only there)."""
    r = G.shape[0]
    Lg = np.empty((r, r))
    if chol(G, Lg)[0] > 0.0:  # every eigenvalue clearly kept: G⁻¹ by its Cholesky factor
        Gi = chol_inverse(Lg)
        low = inv_eig_low(Gi)  # <= the smallest eigenvalue
        top = psd_top_bound(G0 if G0.shape[0] else G) if (G0.shape[0] or ref < 0) else ref  # >= the cut's reference
        if np.isfinite(low) and low > RANK_MARGIN * rcond * max(top, TINY):
            return Gi
    if G0.shape[0]:
        t_lo, t_hi = _diag_max(G0), psd_top_bound(G0)
    elif ref < 0:
        t_lo, t_hi = _diag_max(G), psd_top_bound(G)
    else:
        t_lo = t_hi = ref
    ok, B = psd_pinv_clear(G, rcond, t_lo, t_hi)
    if ok:  # a clear rank deficiency: G⁺ = B Bᵀ
        return B @ np.ascontiguousarray(B.T)
    if G0.shape[0]:
        ref = np.linalg.eigvalsh(G0)[-1]
    w, V = np.linalg.eigh(G)
    top = w[-1] if ref < 0 else ref
    keep = np.flatnonzero(w > rcond * max(top, TINY))
    Vk = np.ascontiguousarray(V[:, keep])  # (r, kept)
    Vw = Vk.copy()
    for c in range(keep.shape[0]):
        Vw[:, c] /= w[keep[c]]
    return Vw @ np.ascontiguousarray(Vk.T)


@njit(cache=True, error_model="numpy")
def _weighted(X, Minv, rcond, ref, G0):  # pragma: no cover - compiled
    """:func:`weighted_inverse`, with the reference ``ref`` the largest eigenvalue of G0 (r0, r0)
    where G0 is not empty: M⁻¹ Xᵀ (X M⁻¹ Xᵀ)⁺ by :func:`gram_pinv`."""
    MX = Minv @ np.ascontiguousarray(X.T)
    if MX.shape[1] == 0:
        return MX
    G = X @ MX
    G = 0.5 * (G + G.T)
    return MX @ gram_pinv(G, rcond, ref, G0)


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
    u = np.empty(n)  # the pivot's column of L, contiguous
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
            u[i] = L[i, r] = S[i, r] / d
        for i in range(r + 1, n):  # the trailing block, along its rows (counted from 0: vectorised)
            a = u[i]
            for c in range(n - r - 1):
                S[i, r + 1 + c] -= a * u[r + 1 + c]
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
    low = inv_eig_low(Ci)
    if not (np.isfinite(low) and low > RANK_MARGIN * rcond * max(t_hi, TINY)):
        return False, L
    return True, L @ Ci
