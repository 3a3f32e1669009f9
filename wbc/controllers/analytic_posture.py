"""The null-space posture's least squares (33) of a saturation pass, compiled: Γ0 = Y⁺ r for a
posture level on every actuated joint when some joints are fixed at their limit, Y = W E_f (k, k_f)
(W's columns of the free joints, the rows of every joint), its null space null(W_f) known from the
contacts (``analytic_kernel.restricted_null``). Each returns ``ok`` False where it cannot vouch for
the split of Y's singular values at the reference's cut (``np.linalg.pinv(Y, rcond)``); the caller
then takes the next route (``analytic_kernel.motion_torque``: :func:`lstsq_fixed`, then
:func:`lstsq_null`, then the SVD). After editing a kernel here, change the revision lines of
``analytic_kernel`` and ``analytic_pass`` (numba's cache keys their kernels, which call these, by
their own files)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..linalg import TINY
from ..linalg_compiled import RANK_MARGIN, chol, chol_solve_inplace, fro_norm, inv_eig_low
from ..linalg_qr import left_null, qr_least_squares

#: the largest ‖C‖_F = ‖B W_f⁺‖_F that :func:`lstsq_fixed` answers: its rounding grows with ‖C‖²
#: (measured on a strongly coupled W: ‖C‖_F 95 gave 6e-13 against the QR route's 5e-15); Talos's
#: saturation passes on one foot have ‖C‖_F of 2-4
WOODBURY_C_MAX = 30.0


@njit(cache=True, error_model="numpy")
def _split_clear(low, top, Y, Zn, p, rcond):  # pragma: no cover - compiled
    """Whether Y's (k, n) singular values split clearly (by RANK_MARGIN) at the cut rcond · the
    largest, as ``np.linalg.pinv`` cuts: its p nonzero ones >= ``low``, the largest <= ``top`` (and
    >= top / √p), those on range(Zn) (n, z) <= ‖Y Zn‖_F."""
    null_size = fro_norm(Y @ Zn) if Zn.shape[1] else 0.0
    return (np.isfinite(low) and low > RANK_MARGIN * rcond * top
            and null_size * RANK_MARGIN < rcond * top / np.sqrt(p))


@njit(cache=True, error_model="numpy")
def lstsq_null(Y, Zn, r, rcond):  # pragma: no cover - compiled
    """(ok, Y⁺ r (n,)) of Y (k, n) whose null space has the orthonormal basis Zn (n, z) (cut at
    rcond · its largest singular value, as ``np.linalg.pinv``): the least-squares solution in
    null(Y)⊥ = range(B) (B: :func:`~wbc.linalg_qr.left_null` of Zn) by a QR of Y B. ``ok`` False where the split
    of Y's singular values at the cut is not clear (by ``RANK_MARGIN``, with σ_min(Y B) >=
    1/‖R⁻¹‖_F, σ_max <= ‖R‖_F, σ_max >= ‖R‖_F/√p): the caller takes the SVD pseudo-inverse."""
    n = Y.shape[1]
    nz = Zn.shape[1]
    B = left_null(np.ascontiguousarray(Zn)) if nz else np.eye(n)
    p = B.shape[1]
    if p == 0 or Y.shape[0] < p:
        return False, np.zeros(n)
    R, Ri, x = qr_least_squares(Y @ B if nz else Y, r)  # Y B = Q R, x = R⁻¹ Qᵀ r
    if not _split_clear(1.0 / max(fro_norm(Ri), TINY), fro_norm(R), Y, Zn, p, rcond):
        return False, np.zeros(n)
    return True, B @ x if nz else x


@njit(cache=True, error_model="numpy")
def lstsq_fixed(Y, Wp, Zn, fixed, r, rcond):  # pragma: no cover - compiled
    """(ok, Y⁺ r (k_f,)) of Y = W E_f (k, k_f), W's columns of the free joints (all its rows), the
    ``fixed`` joints' rows (s,) the others, by W_f⁺ = ``Wp`` (k_f, k_f), null(W_f)'s basis Zn
    (k_f, z): with B = E_sᵀ Y and C = B W_f⁺ (s, k_f), Y⁺ r = W_f⁺ (I + CᵀC)⁻¹ (r_f + Cᵀ r_s), the
    inverse by Woodbury, (I + CᵀC)⁻¹ = I − Cᵀ (I + C Cᵀ)⁻¹ C (an s × s Cholesky; YᵀY = W_f² + BᵀB,
    and range(Bᵀ) ⊂ range(W_f) since W is positive semidefinite). ``ok`` False where the split of
    Y's singular values at the cut (rcond · the largest, as ``np.linalg.pinv``) is not clear by
    RANK_MARGIN: the nonzero ones >= λ_min⁺(W_f) >= :func:`~wbc.linalg_compiled.inv_eig_low` of
    W_f⁺, the largest <= ‖Y‖_F, those on range(Zn) <= ‖Y Zn‖_F; and where ‖C‖_F > :data:`WOODBURY_C_MAX`
    (the route's rounding grows with ‖C‖²: the QR route's accuracy is kept). The caller then takes
    :func:`lstsq_null`."""
    k, kf = Y.shape
    s = fixed.shape[0]
    nz = Zn.shape[1]
    if s == 0 or kf + s != k or kf == nz:
        return False, np.zeros(kf)
    if not _split_clear(inv_eig_low(Wp), fro_norm(Y), Y, Zn, kf - nz, rcond):
        return False, np.zeros(kf)
    is_free = np.ones(k, dtype=np.bool_)
    is_free[fixed] = False
    rf = r[np.flatnonzero(is_free)]
    rs = r[fixed]
    C = np.ascontiguousarray(Y[fixed]) @ Wp  # (s, k_f)
    if not fro_norm(C) <= WOODBURY_C_MAX:
        return False, np.zeros(kf)
    bv = rf + C.T @ rs
    M = C @ C.T
    for i in range(s):
        M[i, i] += 1.0
    L = np.empty((s, s))
    if not chol(M, L)[0] > 0.0:  # I + C Cᵀ: its eigenvalues >= 1 (a NaN fails)
        return False, np.zeros(kf)
    y = C @ bv
    chol_solve_inplace(L, y)
    return True, Wp @ (bv - C.T @ y)  # (33)
