"""The analytic controller's reaction-force control (35)-(40) in compiled code (numba): the
active-set clamp of ``AnalyticController._clamp``, which the fast path's first solve
(``analytic_kernel.first_solve``) and step 6's passes (``analytic_pass.resolve_pass``) run, and
which ``tests/test_analytic_fast.py`` pins equal to the reference path's. Compiled with
error_model="numpy": a division by zero gives inf/NaN, never a Python exception."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..linalg import TINY
from ..linalg_compiled import chol, gram_pinv, lower_solve_rows, lower_t_solve_rows, rows_matmul


@njit(cache=True, error_model="numpy")
def _whiten(L, F, M):  # pragma: no cover - compiled
    """L⁻¹ M (M (k, p)), Q = L Lᵀ, by forward substitution on a copy; F M where Q has no
    Cholesky factor and F (k, k) is its pseudo-inverse factor (Q⁺ = Fᵀ F) instead."""
    if F.shape[0]:
        return F @ M
    B = np.ascontiguousarray(M).copy()
    lower_solve_rows(L, B)
    return B


@njit(cache=True, error_model="numpy")
def _unwhiten(L, F, M):  # pragma: no cover - compiled
    """L⁻ᵀ M (M (k, p)) by back substitution in place, or Fᵀ M (:func:`_whiten`)."""
    if F.shape[0]:
        return np.ascontiguousarray(F.T) @ M
    lower_t_solve_rows(L, M)
    return M


@njit(cache=True, error_model="numpy")
def _gram(Y):  # pragma: no cover - compiled
    """Yᵀ Y (p, p) of Y (k, p), symmetrised as ``weighted_inverse`` symmetrises its Gram."""
    G = np.ascontiguousarray(Y.T) @ Y
    return 0.5 * (G + G.T)


@njit(cache=True, error_model="numpy")
def clamp(C, d, fz_col, G, f0, W, tau, X, margin, reg, iters, viol_tol, new_tol, rcond):  # pragma: no cover
    """``AnalyticController._clamp`` compiled: the reaction-force control (35)-(40) by an active set
    over the condition rows C f <= d (C (n, m), d (n,), fz_col (n,) each row's normal-force column)
    of the wrenches f = G τ + f0 (9), with the strict levels X (r, k) compensated in the clamp's
    null space; W (k, k) (27). Returns (τ (k,), active rows, max |X Δτ|).

    The weighted inverses M⁻¹ Xᵀ (X M⁻¹ Xᵀ)⁺ of the reference, M = Q = W + ε I, in whitened form:
    Q = L Lᵀ, Ŷ = L⁻¹ Xᵀ, so X Q⁻¹ Xᵀ = Ŷᵀ Ŷ and X# v = L⁻ᵀ Ŷ (ŶᵀŶ)⁺ v (:func:`gram_pinv`, the
    same cuts); the compensation's X# only applied to its vector, never formed."""
    f = G @ tau + f0
    n = C.shape[0]
    k = W.shape[0]
    inset = np.empty(n)
    active = np.zeros(n, dtype=np.bool_)
    viol = C @ f - d
    for i in range(n):
        inset[i] = margin * abs(C[i, fz_col[i]]) * max(f[fz_col[i]], 0.0)
        active[i] = viol[i] > viol_tol
    if not active.any():
        return tau, 0, 0.0
    Q = W + reg * max(np.trace(W) / k, 1e-12) * np.eye(k)
    L = np.empty((k, k))
    F = np.zeros((0, k))
    if not chol(Q, L)[0] > 0.0:  # not positive definite (round-off beyond ε > 0, or NaN): Q⁺ = Fᵀ F
        w, V = np.linalg.eigh(Q)
        F = np.ascontiguousarray(V.T).copy()
        for i in range(k):
            F[i] *= 1.0 / np.sqrt(w[i]) if w[i] > TINY * max(w[-1], TINY) else 0.0
    no_ref = np.zeros((0, 0))
    Yx = _whiten(L, F, np.ascontiguousarray(X.T))  # (k, r): X Q⁻¹ Xᵀ = Yxᵀ Yx
    X_G = _gram(Yx)  # the unprojected levels' X Q⁻¹ Xᵀ: its top eigenvalue the reference below
    CG = rows_matmul(C, G)  # C's rows have one to three nonzeros (a contact's components)
    f_task = G @ tau + f0
    tau_new = tau
    for _ in range(iters):
        idx = np.flatnonzero(active)
        A = np.ascontiguousarray(CG[idx])
        resid = d[idx] - inset[idx] - C[idx] @ f_task
        Ya = _whiten(L, F, np.ascontiguousarray(A.T))  # (k, a)
        A_s = _unwhiten(L, F, Ya @ gram_pinv(_gram(Ya), rcond, -1.0, no_ref))  # (39): Q⁻¹Aᵀ(AQ⁻¹Aᵀ)⁺
        dtau = A_s @ resid  # (40)
        if X.shape[0]:
            # N1 = I − A# A, the clamp's null space, applied and not formed: (X N1)ᵀ whitened,
            # L⁻¹ N1ᵀ Xᵀ = Yx − Ya (X A#)ᵀ, and the compensation y = (X N1)# (−X dtau)
            Yn = Yx - Ya @ np.ascontiguousarray((X @ A_s).T)
            v = gram_pinv(_gram(Yn), rcond, -1.0, X_G) @ (-(X @ dtau))
            y = _unwhiten(L, F, (Yn @ v).reshape((k, 1))).reshape(k)
            dtau = dtau + y - A_s @ (A @ y)
        tau_new = tau + dtau
        viol = C @ (G @ tau_new + f0) - d
        newly = False
        for i in range(n):
            if viol[i] > new_tol and not active[i]:
                active[i] = True
                newly = True
        if not newly:
            break
    err = np.max(np.abs(X @ (tau_new - tau))) if X.shape[0] else 0.0
    return tau_new, int(active.sum()), err
