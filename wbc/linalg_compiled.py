"""Compiled (numba) dense linear algebra for the compiled kernels: a Cholesky factor by loops and
the inverse from it, the inverse of a symmetric PSD matrix, an orthonormal basis of a left null
space, and the compiled twins of ``wbc.linalg``'s ``pinv`` and ``weighted_inverse`` (the same
cuts; tests/test_analytic_fast.py pins the analytic fast path that uses them equal to the
reference path that uses ``wbc.linalg``). Every function is compiled with error_model="numpy":
a division by zero gives inf/NaN, never a Python exception out of the control loop."""

from __future__ import annotations

import numpy as np
from numba import njit

from .linalg import CHOL_PIVOT_MARGIN, TINY


@njit(cache=True, error_model="numpy")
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
def chol_inverse(L):  # pragma: no cover - compiled
    """M⁻¹ (n, n) from M's lower Cholesky factor L: (L⁻¹)ᵀ L⁻¹, symmetric. L⁻¹ row by row, each
    row a combination of the rows above (contiguous access)."""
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
    Minv = np.ascontiguousarray(Li.T @ Li)
    for i in range(n):  # symmetric to the last bit
        for j in range(i):
            s = 0.5 * (Minv[i, j] + Minv[j, i])
            Minv[i, j] = s
            Minv[j, i] = s
    return Minv


@njit(cache=True, error_model="numpy")
def spd_inverse(M, rcond, scale):  # pragma: no cover - compiled
    """M⁺ (n, n) of a symmetric PSD M: by Cholesky when its pivots pass the test of
    ``wbc.linalg.spd_inverse_solve`` (with ``scale`` its ``ref``), else by an eigen-decomposition
    dropping eigenvalues at or below rcond · max(largest, scale)."""
    n = M.shape[0]
    L = np.empty((n, n))
    dmin, dmax = chol(M, L)
    if dmin > 0.0 and dmin * dmin > rcond * max(dmax * dmax, scale) * CHOL_PIVOT_MARGIN:
        return chol_inverse(L)
    w, V = np.linalg.eigh(M)
    thr = rcond * max(w.max(), scale, TINY)
    out = np.zeros((n, n))
    for j in range(n):
        if w[j] > thr:
            v = V[:, j]
            out += np.outer(v / w[j], v)
    return out


@njit(cache=True, error_model="numpy")
def left_null(B):  # pragma: no cover - compiled
    """An orthonormal basis (m, m − rank) of null(Bᵀ), B (m, n). Where B has full column rank
    (rank n < m, clearly: its R's diagonal within 1e-6 of its largest), the last m − n columns of
    the complete Q of B, from a QR of [B I] (m, n + m); else the left singular vectors past the
    numerical rank (singular values above 1e-12 of the largest). Where n >= m and a QR of Bᵀ says B
    has rank m clearly: none (m, 0)."""
    m, n = B.shape
    if n < m:
        A = np.zeros((m, n + m))
        A[:, :n] = B
        for i in range(m):
            A[i, n + i] = 1.0
        Q, R = np.linalg.qr(A)  # Q (m, m): its first n columns span range(B) when B has full column rank
        rmax, rmin = 0.0, np.inf
        for i in range(n):
            rmax = max(rmax, abs(R[i, i]))
            rmin = min(rmin, abs(R[i, i]))
        if rmin > 1e-6 * max(rmax, TINY):
            return np.ascontiguousarray(Q[:, n:])
    else:  # rank m (clearly, by a QR of Bᵀ): null(Bᵀ) = {0}
        _, R = np.linalg.qr(np.ascontiguousarray(B.T))
        rmax, rmin = 0.0, np.inf
        for i in range(m):
            rmax = max(rmax, abs(R[i, i]))
            rmin = min(rmin, abs(R[i, i]))
        if rmin > 1e-6 * max(rmax, TINY):
            return np.zeros((m, 0))
    U, s, _ = np.linalg.svd(B)
    rank = 0
    for v in s:
        if v > 1e-12 * max(s[0], TINY):
            rank += 1
    return np.ascontiguousarray(U[:, rank:])


@njit(cache=True, error_model="numpy")
def pinv(M, rcond, ref):  # pragma: no cover - compiled
    """``wbc.linalg.pinv``: the SVD pseudo-inverse (n, m) of M (m, n), singular values at or below
    rcond · (ref, or the largest if ref < 0) dropped."""
    if M.shape[0] == 0 or M.shape[1] == 0:
        return np.zeros((M.shape[1], M.shape[0]))
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    top = s[0] if ref < 0 else ref
    keep = np.flatnonzero(s > rcond * max(top, TINY))
    Vs = np.ascontiguousarray(Vt[keep].T)  # (n, kept) / s
    for c in range(keep.shape[0]):
        Vs[:, c] /= s[keep[c]]
    return Vs @ np.ascontiguousarray(U[:, keep].T)


@njit(cache=True, error_model="numpy")
def weighted_inverse(X, Minv, rcond, ref):  # pragma: no cover - compiled
    """``wbc.linalg.weighted_inverse``: X# = M⁻¹ Xᵀ (X M⁻¹ Xᵀ)⁺ (k, r) (29), eigenvalues at or below
    rcond · (ref, or the largest if ref < 0) dropped."""
    MX = Minv @ np.ascontiguousarray(X.T)
    if MX.shape[1] == 0:
        return MX
    G = X @ MX
    w, V = np.linalg.eigh(0.5 * (G + G.T))
    top = w[-1] if ref < 0 else ref
    keep = np.flatnonzero(w > rcond * max(top, TINY))
    Vk = np.ascontiguousarray(V[:, keep])  # (r, kept)
    MV = MX @ Vk
    for c in range(keep.shape[0]):
        MV[:, c] /= w[keep[c]]
    return MV @ np.ascontiguousarray(Vk.T)
