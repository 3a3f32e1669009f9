"""The analytic controller's reaction-force control (35)-(40) in compiled code (numba): the
active-set clamp of ``AnalyticController._clamp``, which the fast path's first solve
(``analytic_kernel.first_solve``) and step 6's passes (``analytic_pass.resolve_pass``) run, and
which ``tests/test_analytic_fast.py`` pins equal to the reference path's. Compiled with
error_model="numpy": a division by zero gives inf/NaN, never a Python exception."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..linalg_compiled import chol, chol_inverse, rows_matmul, weighted_inverse, weighted_inverse_top


@njit(cache=True, error_model="numpy")
def clamp(C, d, fz_col, G, f0, W, tau, X, margin, reg, iters, viol_tol, new_tol, rcond):  # pragma: no cover
    """``AnalyticController._clamp`` compiled: the reaction-force control (35)-(40) by an active set
    over the condition rows C f <= d (C (n, m), d (n,), fz_col (n,) each row's normal-force column)
    of the wrenches f = G τ + f0 (9), with the strict levels X (r, k) compensated in the clamp's
    null space; W (k, k) (27). Returns (τ (k,), active rows, max |X Δτ|)."""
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
    Lq = np.empty((k, k))
    if chol(Q, Lq)[0] > 0.0:  # W is PSD: Q is positive definite
        Qinv = chol_inverse(Lq)
    else:
        Qinv = np.ascontiguousarray(np.linalg.inv(Q))
    X_G = X @ Qinv @ X.T  # the unprojected levels' X Q⁻¹ Xᵀ: its top eigenvalue the reference below
    CG = rows_matmul(C, G)  # C's rows have one to three nonzeros (a contact's components)
    f_task = G @ tau + f0
    tau_new = tau
    for _ in range(iters):
        idx = np.flatnonzero(active)
        A = np.ascontiguousarray(CG[idx])
        resid = d[idx] - inset[idx] - C[idx] @ f_task
        A_s = weighted_inverse(A, Qinv, rcond, -1.0)  # (39)
        dtau = A_s @ resid  # (40)
        if X.shape[0]:
            # N1 = I − A# A, the clamp's null space, applied and not formed: X N1 and N1 y
            XN = X - (X @ A_s) @ A
            y = weighted_inverse_top(XN, Qinv, rcond, X_G) @ (-(X @ dtau))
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
