"""Pseudo-inverses, Cholesky helpers and every rank and conditioning threshold of wbc.

The controllers and the contact dynamics invert matrices that are singular by design:
the acceleration-energy matrix W = S A⁻¹ (I − Pc) Sᵀ (27) loses rank in multi-contact, a
task level that the levels above leave no room for projects to round-off, redundant
contact rows make Λc⁻¹ singular. Each such inverse drops the directions whose eigenvalue
(or singular value) falls below a *relative* threshold, ``rcond · ref``, with ``ref`` the
largest eigenvalue of the matrix itself or, where the matrix is a projection of another
one, of the unprojected matrix (a level with no room left then gets a zero inverse, not
the inverse of round-off). The thresholds are the named constants below; the controllers'
options default to them.

All helpers take and return numpy arrays; shapes are given per function.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import LinAlgError, cho_factor, cho_solve

#: floor of every ``ref`` (so an all-zero matrix gets a zero inverse, never 0/0)
TINY = 1e-300
#: relative eigenvalue threshold of W's pseudo-inverse (27) (``AnalyticController(rank_tol=)``)
W_RANK_RTOL = 1e-8
#: relative threshold of each priority level's (X W⁺ Xᵀ) inverse (29) (``task_rcond=``)
TASK_RCOND = 1e-6
#: the smallest ``task_rcond`` at which the compiled path takes the first level's X# = W⁺ Yᵀ for a
#: level whose rows depend on each other (``analytic_kernel.level_terms``): far above the round-off
#: of X W⁺ Xᵀ's zero eigenvalues (≈ ε κ(W)), which a smaller cut would keep
DEPENDENT_LEVEL_MIN_RCOND = 1e-9
#: default relative threshold of :func:`weighted_inverse` (the reaction-force control (39)-(40))
WEIGHTED_RCOND = 1e-9
#: relative singular-value threshold of the null-space posture's joint-acceleration map (33)-(34)
POSTURE_RCOND = 1e-8
#: relative singular-value threshold of the internal-force and contact-force rows (section V.A)
INTERNAL_RCOND = 1e-8
#: relative eigenvalue threshold of Λc = (Jc A⁻¹ Jcᵀ)⁺ (5)
CONTACT_RCOND = 1e-10
#: relative eigenvalue threshold of a task's Λ = (J Φ Jᵀ)⁺ (15), against its contact-free J A⁻¹ Jᵀ
TASK_LAMBDA_RCOND = 1e-8
#: a Cholesky factor is trusted when its smallest squared pivot exceeds
#: ``rcond · CHOL_PIVOT_MARGIN`` times its largest (else the eigen-decomposition is used)
CHOL_PIVOT_MARGIN = 1e2
#: the joint-space inertia A is near-singular (links of zero inertia and no armature) when its
#: smallest squared Cholesky pivot is at or below this fraction of the largest (:func:`inertia_chol`)
INERTIA_RCOND = 1e-12
#: then every actuated joint gets a rotor inertia of this fraction of A's largest joint diagonal
#: entry added to its diagonal before the factorisation (:func:`inertia_chol`)
INERTIA_FLOOR_RTOL = 1e-4
#: the QP's relative singular-value threshold of the rank of the internal-force stack
#: [Jc,bᵀ; C_int], of the base rows (split reference) and of a hierarchy level's kept task rows
QP_RANK_RTOL = 1e-9
#: the QP's relative singular-value threshold of the contact Jacobian's rank (hierarchy's null space)
JACOBIAN_RANK_RTOL = 1e-10
#: Tikhonov term of a QP hierarchy's pure task level (keeps it strictly convex)
LEVEL_TIKHONOV = 1e-10
#: the LU pivot threshold of the QP's variable reduction: rows whose smallest pivot is below this
#: fraction of the largest are (numerically) dependent, and the equalities are kept
PIVOT_RTOL = 1e-10


def chol(M: np.ndarray):
    """Lower Cholesky factor of a symmetric positive-definite M (n, n), for :func:`cho_solve`.

    Raises ``numpy.linalg.LinAlgError`` when M is not positive definite."""
    return cho_factor(M, lower=True, check_finite=False)


def chol_solve(factor, B: np.ndarray) -> np.ndarray:
    """M⁻¹ B (n,) or (n, k) from the factor of :func:`chol`."""
    return cho_solve(factor, B, check_finite=False)


def inertia_chol(A: np.ndarray, n_base: int = 0) -> tuple[tuple, float]:
    """(Cholesky factor for :func:`chol_solve`, floor δ [kg·m²]) of a joint-space inertia A (n, n).

    A as it is (δ = 0) when its smallest squared pivot exceeds ``INERTIA_RCOND`` times its
    largest; otherwise (a link of zero inertia without armature leaves a joint with no inertia,
    and the factorisation fails or returns a meaningless pivot) A + δ I on the joint rows
    (n_base: the floating base's rows, left as they are), δ = ``INERTIA_FLOOR_RTOL`` times the
    largest joint diagonal entry: a rotor inertia on every joint. Raises
    ``numpy.linalg.LinAlgError`` when even that is not positive definite; a non-finite A gives a
    non-finite factor (the callers check their results for that)."""
    try:
        c = chol(A)
        d = np.abs(np.diag(c[0]))
        if d.min() ** 2 > INERTIA_RCOND * d.max() ** 2:
            return c, 0.0
    except LinAlgError:
        pass
    diag = np.diag(A)
    delta = INERTIA_FLOOR_RTOL * max(float(np.max(diag[n_base:], initial=0.0)), float(np.max(diag)) * 1e-3, TINY)
    Af = A.copy()
    Af[np.arange(n_base, A.shape[0]), np.arange(n_base, A.shape[0])] += delta
    return chol(Af), delta


def pinv_sym(M: np.ndarray, rtol: float = W_RANK_RTOL) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M⁺, range basis (n, r), null-space basis (n, n − r)) of a symmetric PSD M (n, n).

    Eigenvalues at or below ``rtol`` times the largest are treated as zero."""
    w, V = np.linalg.eigh(M)
    keep = w > rtol * max(w[-1], TINY)
    Vr = V[:, keep]
    return (Vr / w[keep]) @ Vr.T, Vr, V[:, ~keep]


def weighted_inverse(X: np.ndarray, Minv: np.ndarray, rcond: float = WEIGHTED_RCOND,
                     ref: float | None = None) -> np.ndarray:
    """X# = M⁻¹ Xᵀ (X M⁻¹ Xᵀ)⁺ (k, r) of X (r, k): the inverse minimising τᵀ M τ (29)-(30).

    ``Minv`` (k, k) may be a pseudo-inverse. Eigenvalues of X M⁻¹ Xᵀ at or below
    ``rcond · ref`` are dropped; ``ref`` defaults to the largest one. For a projected X (a
    lower priority level X Nᵀ) pass the largest eigenvalue of the UNprojected X M⁻¹ Xᵀ
    (:func:`top_eig`): a level that the levels above leave no room for then gets a zero
    inverse, not the inverse of round-off.
    """
    MX = Minv @ X.T
    if MX.shape[1] == 0:
        return MX
    G = X @ MX
    w, V = np.linalg.eigh(0.5 * (G + G.T))
    top = w[-1] if ref is None else ref
    keep = w > rcond * max(top, TINY)
    Vk = V[:, keep]
    return (MX @ Vk / w[keep]) @ Vk.T


def top_eig(X: np.ndarray, Minv: np.ndarray) -> float:
    """Largest eigenvalue of X M⁻¹ Xᵀ (0 for an empty X (0, k))."""
    if X.shape[0] == 0:
        return 0.0
    return float(np.linalg.eigvalsh(X @ Minv @ X.T)[-1])


def pinv(M: np.ndarray, rcond: float, ref: float | None = None) -> np.ndarray:
    """Pseudo-inverse (n, m) of M (m, n) by SVD, dropping singular values at or below
    ``rcond · ref`` (``ref``: the largest singular value by default)."""
    if M.size == 0:
        return np.zeros((M.shape[1], M.shape[0]))
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    top = s[0] if ref is None else ref
    keep = s > rcond * max(top, TINY)
    return (Vt[keep].T / s[keep]) @ U[:, keep].T


def spd_inverse_solve(M: np.ndarray, B: np.ndarray, rcond: float = CONTACT_RCOND,
                      scale: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(M⁺ B, M⁺) for a symmetric positive semi-definite M (n, n) and B (n, k).

    By Cholesky when M is well conditioned; when it is singular or nearly so (redundant
    contact constraints, a stacked task whose rows conflict), by an eigen-decomposition
    pseudo-inverse that drops eigenvalues at or below ``rcond`` times the largest. A Cholesky
    factorisation that merely succeeds is not enough: on a singular M it returns a tiny
    pivot and an enormous, meaningless inverse.

    ``scale`` (optional) is an absolute magnitude the eigenvalues are also measured against:
    when every eigenvalue of M is rounding noise (a task wholly blocked by the contacts), a
    threshold relative to M's own largest eigenvalue would keep that noise.
    """
    n = M.shape[0]
    ref = 0.0 if scale is None else float(scale)
    try:
        c = chol(M)
        d = np.abs(np.diag(c[0]))
        if d.min() ** 2 > rcond * max(d.max() ** 2, ref) * CHOL_PIVOT_MARGIN:
            Minv = chol_solve(c, np.eye(n))
            return Minv @ B, Minv
    except LinAlgError:
        pass
    w, V = np.linalg.eigh(M)
    keep = w > rcond * max(w.max(), ref, TINY)
    Minv = (V[:, keep] / w[keep]) @ V[:, keep].T
    return Minv @ B, Minv
