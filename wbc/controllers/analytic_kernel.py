"""The analytic controller's compiled terms: the contact dynamics (5)-(12), each strict level's
task dynamics (15)-(18), (21), (23), and W⁺ of (27) without an eigen-decomposition (numba).

``AnalyticController(fast=True)`` (the default) runs steps 1-5 here in one call
(:func:`first_solve`) and builds its :class:`~.analytic_limits.StepTerms` from it; step 6 (the
torque limits) is then the same code as the reference path's (``fast=False``, which builds the
terms with ``wbc.dynamics`` and takes W⁺ from ``wbc.linalg.pinv_sym``). The two are pinned equal
by ``tests/test_analytic_fast.py``. The dense linear algebra is ``wbc.linalg_compiled``'s and
``wbc.linalg_qr``'s.

Factorisations, each done once per step, all by compiled loops (no LAPACK call on the usual
path): A's factor along the kinematic tree (``RobotModel.dof_tree``: A = Lᵀ L without fill-in)
and A⁻¹ from it (then Jc A⁻¹ and the levels' J Φ by row products that skip the Jacobians'
structural zeros); a Cholesky of Λc⁻¹ (m); a Cholesky of each level's J Φ Jᵀ, or where its pivots
say it is singular (rows that depend on each other, as the behaviours' CoM + torso + pelvis level
in double support) a pivoted Cholesky whose remainder is at round-off (an eigen-decomposition
pseudo-inverse where neither decides, as ``wbc.linalg.spd_inverse_solve``'s); Householder QRs of
Jc,b (m, n_base) and of Jc,uᵀ N (k, z); a Cholesky of W + Z Zᵀ; in the motion torque, a Cholesky
(or that pivoted Cholesky) of each level's X W⁺ Xᵀ and a QR of the internal-force rows, each only
where exact bounds show every eigenvalue or singular value clear of its cut
(``wbc.linalg_compiled.weighted_inverse``, ``psd_pinv_clear``, ``wbc.linalg_qr.pinv``; else the
eigen-decomposition or SVD that the reference uses).

W⁺ by one Cholesky. With Γ = Sᵀτ and Φ = A⁻¹ (I − Pc) (10), Φ x = 0 exactly for x in range(Jcᵀ)
(Φ Jcᵀ = A⁻¹Jcᵀ − A⁻¹Jcᵀ Λc Λc⁻¹ = 0, Jc of full row rank), and Φ is PSD, so W τ = 0 iff
Sᵀτ = Jcᵀ y: the base rows say Jc,bᵀ y = 0 and then τ = Jc,uᵀ y (Jc = [Jc,b Jc,u], base and
actuated columns). Hence null(W) = Jc,uᵀ null(Jc,bᵀ): the torques that change only the contact
wrenches (the internal forces of section V.A). With Z an orthonormal basis of it (by two Cholesky-QR
passes of Jc,uᵀ N, or where it is ill-conditioned the first columns of the complete Q of its
Householder QR; N an orthonormal basis of null(Jc,bᵀ) from the
complete Q of a QR of Jc,b), W + Z Zᵀ is positive definite with W's eigenvalues on Z⊥ and 1 on
Z, so W⁺ = (W + Z Zᵀ)⁻¹ − Z Zᵀ.

The first level's weighted inverse (29) without X W⁺ Xᵀ. Where the contacts fix the base (Jc,b
of full column rank n_base: one sole or more; then null(W) has dimension m − n_base), Φ = U Uᵀ
has rank nv − m = rank W and S U has full column rank, so Φ Sᵀ W⁺ S Φ = U (SU)⁺ (SU) Uᵀ = Φ. Then
X W⁺ Xᵀ = Λ (J Φ Jᵀ) Λ = Λ, and with Y = J Φ Sᵀ (X = Λ Y) the inverse is X# = W⁺ Xᵀ Λ⁺ = W⁺ Yᵀ
on range(Λ), where F and X's rows lie: τ = W⁺ (Yᵀ F) by products with vectors
(:func:`motion_torque`'s ``Y0``), where Λ came from J Φ Jᵀ by the Cholesky test or a clear rank
deficiency and its spectrum clears the weighted inverse's cut by RANK_MARGIN (the reference's cut
then keeps the same eigenvalues; :func:`level_terms`' ``clear``).

The kernel says when its answer might differ from the reference's (``status`` ≠ 0, the caller
then runs the reference path): A near-singular (the reference adds a rotor-inertia floor,
``wbc.linalg.inertia_chol``), Λc⁻¹ near-singular (redundant contact rows), Jc,uᵀ N rank
deficient, or W's spectrum not clearly split by ``rank_tol`` (a non-null eigenvalue within a
factor ``RANK_MARGIN`` of the threshold rank_tol·λmax, with W's smallest non-null eigenvalue bounded
below by 1/min(‖(W + ZZᵀ)⁻¹‖_F, ‖(W + ZZᵀ)⁻¹‖_∞) and λmax above by min(trace W, ‖W‖_∞); or ‖W Z‖_F not
far below the threshold).

numba's disk cache keys a kernel by its own file: after editing a kernel of ``analytic_clamp``,
``analytic_posture`` or ``wbc.linalg_compiled`` that this module calls, change this file too (this
line counts: revision, a pass's posture by Woodbury, ``WOODBURY_C_MAX``, one clear-split test
``_split_clear``, ``pivoted_chol``'s trailing update by rows, ``tree_inverse``'s norms vectorised,
the bounds' norms without temporaries, ``fro_norm``, the clamp's C G by rows,
``lower_solve_inplace``, ``tree_inverse``'s test by ``inv_eig_low``, the force tasks' ``qr_lstsq``, the clamp
whitened by Q's Cholesky factor and ``gram_pinv``, one QR least squares ``qr_least_squares``)
and ``analytic_pass``'s revision line.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..linalg import (
    CHOL_PIVOT_MARGIN,
    CONTACT_RCOND,
    DEPENDENT_LEVEL_MIN_RCOND,
    INERTIA_RCOND,
    TASK_LAMBDA_RCOND,
    TINY,
)
from ..linalg_compiled import (
    RANK_MARGIN,
    chol,
    chol_inverse,
    fro_norm,
    inv_eig_low,
    psd_top_bound,
    rows_matmul,
    spd_inverse,
    sym_sub_product,
    tree_inverse,
    weighted_inverse,
    weighted_inverse_top,
)
from ..linalg_qr import (
    chol_qr,
    diag_ratio_ok,
    householder,
    left_null,
    pinv,
    pinv_between,
    q_columns,
    qr_lstsq,
    qr_pinv,
)
from .analytic_clamp import clamp
from .analytic_posture import lstsq_fixed, lstsq_null

# Every kernel is compiled with error_model="numpy": a division by zero gives inf/NaN (caught as
# a non-finite torque, a failure status), never a Python exception out of the control loop.

#: the kernel's statuses (``info["fast_fallback"]`` names them when the reference path runs instead)
STATUS = {
    0: "ok",
    1: "mass matrix near-singular (the reference adds a rotor-inertia floor)",
    2: "contact matrix Jc A⁻¹ Jcᵀ near-singular",
    3: "null(W) basis rank deficient",
    4: "W's spectrum too close to rank_tol",
}
# RANK_MARGIN (``wbc.linalg_compiled``): the factor between W's spectrum and ``rank_tol`` that the
# kernel asks for (else status 4); the reference's eigenvalues are off by ≈ k ε λmax ≪ rank_tol λmax


@njit(cache=True, error_model="numpy")
def _inertia_inverse(A, tree):  # pragma: no cover - compiled
    """(ok, A⁻¹): along the kinematic tree (``tree`` (2, nv): ``RobotModel.dof_tree``,
    :func:`~wbc.linalg_compiled.tree_inverse`), or by a dense Cholesky where ``tree`` is None; ``ok``
    False where A might be near-singular (the reference then adds a rotor-inertia floor)."""
    if tree is None:
        nv = A.shape[0]
        L = np.empty((nv, nv))
        dmin, dmax = chol(A, L)
        if not (dmin > 0.0 and dmin * dmin > INERTIA_RCOND * dmax * dmax):
            return False, L
        return True, chol_inverse(L)
    return tree_inverse(A, tree[0], tree[1])


@njit(cache=True, error_model="numpy")
def contact_terms(A, b, g, Jc, dJc, nb, tree=None):  # pragma: no cover - compiled
    """(status, Phi (nv, nv), AinvJcT (nv, m), Lambda_c (m, m), JcbarT (m, nv), mu_c (m,), p_c (m,),
    qdd0 (nv,)): the contact dynamics (5)-(10) of A (nv, nv), b, g (nv,), Jc (m, nv), J̇c v (m,);
    ``nb`` base rows; ``tree``: A's sparsity (:func:`_inertia_inverse`). ``status`` 1: A
    near-singular, 2: Λc⁻¹ near-singular (the other outputs are then not meaningful)."""
    nv = A.shape[0]
    m = Jc.shape[0]
    ok, Ainv = _inertia_inverse(A, tree)
    if not ok:
        return 1, Ainv, np.zeros((nv, m)), np.zeros((m, m)), np.zeros((m, nv)), np.zeros(m), np.zeros(m), b
    bg = b + g
    if m == 0:
        return (0, Ainv, np.zeros((nv, 0)), np.zeros((0, 0)), np.zeros((0, nv)), np.zeros(0), np.zeros(0),
                -(Ainv @ bg))
    JA = rows_matmul(Jc, Ainv)  # Jc A⁻¹ (m, nv)
    Lc_inv = JA @ np.ascontiguousarray(Jc.T)  # Λc⁻¹ = Jc A⁻¹ Jcᵀ (5)
    Lc_inv = 0.5 * (Lc_inv + Lc_inv.T)
    Lm = np.empty((m, m))
    dmin, dmax = chol(Lc_inv, Lm)
    AinvJcT = np.ascontiguousarray(JA.T)  # (nv, m), A symmetric
    if not (dmin > 0.0 and dmin * dmin > CONTACT_RCOND * dmax * dmax * CHOL_PIVOT_MARGIN):
        return 2, Ainv, AinvJcT, Lm, np.zeros((m, nv)), np.zeros(m), np.zeros(m), b
    Lambda_c = chol_inverse(Lm)  # (5)
    JcbarT = Lambda_c @ JA  # (8)
    Ld = Lambda_c @ dJc
    mu_c = JcbarT @ b - Ld  # (6)
    p_c = JcbarT @ g  # (7)
    Phi = sym_sub_product(Ainv, JA, JcbarT)  # A⁻¹ (I − Pc) = A⁻¹ − A⁻¹Jcᵀ Λc Jc A⁻¹, (10)-(11)
    qdd0 = -(Phi @ bg) - AinvJcT @ Ld
    return 0, Phi, AinvJcT, Lambda_c, JcbarT, mu_c, p_c, qdd0


@njit(cache=True, error_model="numpy")
def level_terms(Phi, AinvJcT, Lambda_c, dJc, b, g, J, dJ, fs, nb, task_rcond=-1.0):  # pragma: no cover - compiled
    """(X (r, k), F (r,), Y (r, k), clear) of a strict level with stacked J (r, nv), J̇v, f* (r,): Λ, J̄ᵀ,
    μ, p (15)-(18) as ``wbc.dynamics.task_dynamics`` computes them, F = Λ f* + μ + p (21), X = J̄ᵀ Sᵀ
    (23); where ``task_rcond`` >= 0 (else Y has no rows and ``clear`` is False), Y = J Φ Sᵀ
    (X = Λ Y) and ``clear``: whether Λ = (J Φ Jᵀ)⁺ by the Cholesky test or a clear
    rank deficiency (its dropped eigenvalues at round-off: dependent rows; then only where
    ``task_rcond`` >= ``wbc.linalg.DEPENDENT_LEVEL_MIN_RCOND``) and every nonzero
    eigenvalue of Λ clears RANK_MARGIN times the cut ``task_rcond`` (relative to its largest) of
    the weighted inverse (29), by λ_min⁺(Λ) >= 1/min(‖Λ⁻¹‖_F,
    ‖Λ⁻¹‖_∞) and λ_max(Λ) <= :func:`~wbc.linalg_compiled.psd_top_bound` (:func:`motion_torque`)."""
    JPhi = rows_matmul(J, Phi)  # J A⁻¹ (I − Pc)
    r = J.shape[0]
    Linv = JPhi @ J.T  # Λ⁻¹ = J Φ Jᵀ (15)
    Linv = 0.5 * (Linv + Linv.T)
    free = np.empty(r)  # the contact-free J A⁻¹ Jᵀ's diagonal: the scale of a blocked direction
    JAJc = rows_matmul(J, AinvJcT)
    JAJcL = rows_matmul(JAJc, Lambda_c)
    for i in range(r):
        acc = Linv[i, i]
        for c in range(JAJc.shape[1]):
            acc += JAJcL[i, c] * JAJc[i, c]
        free[i] = acc
    Lam, how = spd_inverse(Linv, TASK_LAMBDA_RCOND, free.max())  # (15)
    JbarT = Lam @ JPhi  # (16)
    mu = JbarT @ b - Lam @ dJ  # (17)
    if AinvJcT.shape[1]:
        mu = mu + Lam @ (JAJc @ (Lambda_c @ dJc))
    p = JbarT @ g  # (18)
    F = Lam @ fs + mu + p  # (21)
    X = np.ascontiguousarray(JbarT[:, nb:])  # (23)
    if task_rcond < 0.0:  # not asked: no Y, no bound
        return X, F, np.zeros((0, X.shape[1])), False
    clear = False
    # a clear rank deficiency (how 1) only where the cut is far above the round-off of the dropped
    # eigenvalues (else the reference's weighted inverse would keep them)
    if r and (how == 0 or (how == 1 and task_rcond >= DEPENDENT_LEVEL_MIN_RCOND)):
        low = inv_eig_low(Linv)  # <= Λ's smallest nonzero eigenvalue
        clear = np.isfinite(low) and low > RANK_MARGIN * task_rcond * max(psd_top_bound(Lam), TINY)
    return X, F, np.ascontiguousarray(JPhi[:, nb:]), clear


@njit(cache=True, error_model="numpy")
def null_basis(Jc, nb):  # pragma: no cover - compiled
    """(status, Z (k, z)): an orthonormal basis of null(W) = Jc,uᵀ null(Jc,bᵀ) (module docstring),
    k = nv − nb; status 3 when Jc,uᵀ N is rank deficient."""
    m, nv = Jc.shape
    k = nv - nb
    Ju = np.ascontiguousarray(Jc[:, nb:].T)  # (k, m)
    if m == 0:
        return 0, np.zeros((k, 0))
    if nb == 0:
        N = np.eye(m)
    else:
        N = left_null(np.ascontiguousarray(Jc[:, :nb]))  # (m, m − rank): null(Jc,bᵀ)
    nz = N.shape[1]
    if nz == 0:
        return 0, np.zeros((k, 0))
    if nz > k:
        return 3, np.zeros((k, 0))
    Y = rows_matmul(Ju, N)  # (k, z): Jc,uᵀ N, Jc,u's zeros (the joints off each contact's chain) skipped
    ok, Z = chol_qr(Y)  # range(Y), orthonormal to round-off, where Y is clearly of full rank
    if ok:
        return 0, Z
    R, V, beta = householder(Y)
    if not diag_ratio_ok(R, 1e-9):
        return 3, np.zeros((k, 0))
    return 0, q_columns(V, beta, 0, nz)  # range(Y): orthonormal to round-off, whatever κ(Y)


@njit(cache=True, error_model="numpy")
def restricted_null(Z, free):  # pragma: no cover - compiled
    """(status, Z_f (k_f, z_f)): an orthonormal basis of null(W_f), W_f = E_fᵀ W E_f over the free
    joints (bool (k,)), from Z (k, z) of null(W): W_f τ_f = 0 iff E_f τ_f = Z c, i.e. c in
    null(Z_s) (Z_s: Z's fixed rows), so Z_f = (Z N_s)'s free rows, orthonormal as Z and N_s are.
    Status 3 when Z_s's rank is ambiguous."""
    kf = 0
    for j in range(free.shape[0]):
        kf += free[j]
    nz = Z.shape[1]
    fixed = np.flatnonzero(~free)
    if nz == 0:
        return 0, np.zeros((kf, 0))
    Zs = np.ascontiguousarray(Z[fixed])
    if Zs.shape[0] == 0:
        Ns = np.eye(nz)
    else:
        _, s, Vt = np.linalg.svd(Zs)
        rank = 0
        for v in s:
            if v > 1e-6:  # Z_s's singular values are <= 1 (orthonormal Z)
                rank += 1
            elif v > 1e-10:
                return 3, np.zeros((kf, 0))
        Ns = np.ascontiguousarray(Vt[rank:].T)  # (z, z − rank)
    return 0, np.ascontiguousarray((Z @ Ns)[np.flatnonzero(free)])


@njit(cache=True, error_model="numpy")
def pinv_null(W, Z, rank_tol):  # pragma: no cover - compiled
    """(status, W⁺ (k, k)) = (W + Z Zᵀ)⁻¹ − Z Zᵀ of W (k, k) (27) with Z (k, z) an orthonormal basis
    of null(W); status 4 when the split of W's spectrum by ``rank_tol`` is not clear (module
    docstring; W⁺ is then not meaningful)."""
    k = W.shape[0]
    if k == 0:  # every joint fixed
        return 0, W
    nz = Z.shape[1]
    ZT = np.ascontiguousarray(Z.T)  # (z, k)
    ZZ = Z @ ZT if nz else np.zeros((k, k))
    for i in range(k):  # symmetric to the last bit
        for j in range(i):
            ZZ[j, i] = ZZ[i, j]
    M = W + ZZ
    L = np.empty((k, k))
    dmin, _ = chol(M, L)
    if not dmin > 0.0:
        return 4, W
    Minv = chol_inverse(L)
    lam_max = psd_top_bound(W)  # >= W's largest eigenvalue (trace, ‖W‖_∞)
    # <= W's smallest eigenvalue on Z⊥ (‖·‖_F and ‖·‖_∞ bound (W + ZZᵀ)⁻¹'s largest eigenvalue)
    lam_min = inv_eig_low(Minv)
    null_size = fro_norm(W @ Z) if nz else 0.0  # ‖W Z‖_F >= |W's eigenvalues on Z|
    if not (lam_min > RANK_MARGIN * rank_tol * lam_max and null_size * RANK_MARGIN < rank_tol * lam_max / k):
        return 4, W
    Minv -= ZZ  # symmetric: both terms are
    return 0, Minv


@njit(cache=True, error_model="numpy")
def w_pinv(W, Jc, nb, rank_tol):  # pragma: no cover - compiled
    """(status, W⁺ (k, k), Z (k, z)) of W (k, k) (27): :func:`null_basis` then :func:`pinv_null`."""
    st, Z = null_basis(Jc, nb)
    if st:
        return st, W, Z
    st, Wp = pinv_null(W, Z, rank_tol)
    return st, Wp, Z


@njit(cache=True, error_model="numpy")
def motion_torque(Wp, Z, X, F, lev, PhiS, qdd0, Jp, dJp, fsp, post, G, f0, Cf, tf, Ci, task_rcond,
                  posture_rcond, internal_rcond, Y0=None, fixed=None):  # pragma: no cover - compiled
    """Steps 2-4 of ``AnalyticController._torque`` (k joints): the strict levels (29)-(32), the
    null-space posture levels (33)-(34), the motion part kept, and the internal forces in null(W)
    (section V.A). X (r, k), F (r,): the strict levels stacked, level i rows lev[i]:lev[i+1]; Jp,
    dJp, fsp: the posture levels stacked, level i rows post[i, 0]:post[i, 1], post[i, 2] = 1 when
    it is every actuated joint, all free (Y = W), 2 when every actuated joint with some fixed (a
    saturation pass: null(Y) = null(W_f) = range(Z), :func:`~.analytic_posture.lstsq_null`); Cf (nf, m), tf (nf,):
    the contact-force tasks' rows and targets; Ci (ni, m): the V.A rows (``internal_force_rows``).
    ``Y0`` (r₀, k): the first level's J Φ Sᵀ where X W⁺ Xᵀ = Λ (:func:`first_solve`: the contacts fix
    the base; then X# = W⁺ Xᵀ Λ⁺ = W⁺ Y0ᵀ, by products with vectors where no matrix X# is needed),
    or no rows. ``fixed`` (s,): on a saturation pass, the fixed joints' positions among the k actuated
    rows of a posture level flagged 2 (:func:`~.analytic_posture.lstsq_fixed`), or None. Returns τ (k,)."""
    k = Wp.shape[0]
    tau = np.zeros(k)
    n_lev = lev.shape[0] - 1
    NT = np.zeros((0, 0))  # (32), formed only where a second level projects by it
    X0, Xs0 = np.zeros((0, k)), np.zeros((k, 0))  # the first level's X and X#: Nᵀ = I − X0# X0 (32)
    by_y = Y0 is not None and n_lev > 0 and Y0.shape[0] == lev[1] - lev[0] and Y0.shape[0] > 0
    for i in range(n_lev):
        Xi = np.ascontiguousarray(X[lev[i]:lev[i + 1]])
        Fi = F[lev[i]:lev[i + 1]]
        if i == 0:
            if by_y:  # X# = W⁺ Y0ᵀ (29): formed only where a second level projects by it
                tau += Wp @ (Y0.T @ Fi)  # (30)
                X0 = Xi
                if n_lev > 1:
                    Xs0 = Wp @ np.ascontiguousarray(Y0.T)
                    NT = np.eye(k) - Xs0 @ Xi  # (32)
                continue
            Xs = weighted_inverse(Xi, Wp, task_rcond, -1.0)  # (29)
            tau += Xs @ Fi
            X0, Xs0 = Xi, Xs
            if n_lev > 1:
                NT = np.eye(k) - Xs @ Xi  # (32)
        else:
            Xh = Xi @ NT
            Xs = weighted_inverse_top(Xh, Wp, task_rcond, Xi @ Wp @ Xi.T)  # (29), the unprojected rows' top
            tau += NT @ (Xs @ (Fi - Xi @ tau))
            NT = NT - NT @ Xs @ Xh  # (32)
    for i in range(post.shape[0]):
        J = np.ascontiguousarray(Jp[post[i, 0]:post[i, 1]])
        r = fsp[post[i, 0]:post[i, 1]] - J @ qdd0 - dJp[post[i, 0]:post[i, 1]]
        if post[i, 2] == 1:
            g0 = Wp @ r  # (33) every actuated joint: Y = W
        else:
            # a posture level on every actuated joint (J = S exactly): S PhiS is PhiS's actuated rows
            Y = np.ascontiguousarray(PhiS[PhiS.shape[0] - J.shape[0]:]) if post[i, 2] == 2 else J @ PhiS
            ok = False
            if post[i, 2] == 2 and fixed is not None:  # every actuated joint, some fixed: Y = W E_f
                ok, g0 = lstsq_fixed(Y, Wp, Z, fixed, r, posture_rcond)  # (33)
            if post[i, 2] == 2 and not ok:  # null(Y) = null(W_f), spanned by Z
                ok, g0 = lstsq_null(Y, Z, r, posture_rcond)  # (33)
            if not ok:
                g0 = np.linalg.pinv(Y, rcond=posture_rcond) @ r  # (33)
        if n_lev > 1:
            tau += NT @ g0  # (34)
        elif n_lev == 1 and by_y:
            tau += g0 - Wp @ (Y0.T @ (X0 @ g0))  # (34), Nᵀ g0 = g0 − W⁺ Y0ᵀ X0 g0 by (32)
        elif n_lev == 1:
            tau += g0 - Xs0 @ (X0 @ g0)  # (34), Nᵀ g0 by (32) without forming Nᵀ
        else:
            tau += g0  # (34)
    nz = Z.shape[1]
    if nz == 0:
        return tau
    tau -= Z @ (Z.T @ tau)
    if Cf.shape[0] == 0 and Ci.shape[0] == 0:
        return tau
    f_task = G @ tau + f0
    GZ = G @ Z
    z = np.zeros(nz)
    N = np.eye(nz)
    if Cf.shape[0]:
        M = Cf @ GZ
        r = tf - Cf @ f_task
        ok, z = qr_lstsq(M, r, internal_rcond)  # the force tasks fix every internal force, clearly:
        if ok:  # z = M⁺ r, N = I − M⁺ M = 0 (to round-off), the V.A rows left no freedom
            return tau + Z @ z
        Mp = pinv(M, internal_rcond, -1.0)
        z = Mp @ r
        N = N - Mp @ M
    if Ci.shape[0]:
        CGZ = Ci @ GZ
        if Cf.shape[0]:  # the cut relative to the unprojected rows' largest singular value
            CGZN = CGZ @ N
            # the cut at σ_max(CGZ), within [‖CGZ‖_F / √min(shape), ‖CGZ‖_F]: where ‖CGZN‖_F is clearly
            # below it every value is dropped (the force tasks leave V.A no freedom); where every
            # value clears it, a QR; where each value is clear of it, one SVD; else the exact σ_max
            top = fro_norm(CGZ)
            low = top / np.sqrt(max(min(CGZ.shape[0], CGZ.shape[1]), 1))
            ok = False
            if fro_norm(CGZN) * RANK_MARGIN < internal_rcond * low:
                ok, P = True, np.zeros((CGZN.shape[1], CGZN.shape[0]))
            elif CGZN.size:
                ok, P = qr_pinv(CGZN, internal_rcond, top)
                if not ok:  # (a V.A row the force tasks leave no freedom: its value at round-off)
                    ok, P = pinv_between(CGZN, internal_rcond, low, top)
            if not ok:
                P = pinv(CGZN, internal_rcond, np.linalg.svd(CGZ)[1][0] if CGZ.size else 0.0)
        else:  # N = I without force tasks
            P = pinv(CGZ, internal_rcond, -1.0)
        z = z + N @ (P @ (-(Ci @ (f_task + GZ @ z))))
    return tau + Z @ z


@njit(cache=True, error_model="numpy")
def first_solve(A, b, g, Jc, dJc, nb, Jt, rt, lev, post, Cf, tf, Ci, C, d, fz_col, rank_tol, rcond, iprm, tau_max,
                tree=None):
    # pragma: no cover - compiled
    """Steps 1-5 of the step in one call (``AnalyticController._solve``'s fast path): the contact
    dynamics (:func:`contact_terms`), each strict level's X, F (:func:`level_terms`), W⁺ and null(W)
    (:func:`w_pinv`), the motion torque (:func:`motion_torque`) and the reaction-force control
    (:func:`clamp`, where ``iprm[0]``).

    A (nv, nv), b, g (nv,), Jc (m, nv), J̇c v (m,); Jt (r, nv), rt (r,): every motion task's J and
    f* − J̇v, the strict levels first (level i rows lev[i]:lev[i+1]), then the posture levels (rows
    post[i, 0]:post[i, 1] of Jt, post[i, 2] = 1 when every actuated joint); Cf, tf, Ci: as
    :func:`motion_torque`'s; C, d, fz_col: the contact conditions (:func:`clamp`). ``rcond``: the
    task, posture, internal and weighted thresholds, clamp margin, regularisation, violation and
    new-violation tolerances; ``iprm``: (clamp on, clamp iterations); ``tau_max`` (k,) the torque
    limits [N·m]; ``tree``: A's sparsity (``RobotModel.dof_tree``; None: a dense Cholesky of A).

    Returns (status, τ (k,), active rows, max |X Δτ| of the clamp, q̈ (nv,) at τ (10), max |f* − J̇v|
    over the strict rows, the joints with |τ_j| > τ_max,j (−1: τ is not finite), z = dim null(W),
    and the other terms in one flat array (:func:`unpack_terms`: W (k, k), PhiS (nv, k), X (r_s, k),
    F (r_s,), q̈0 (nv,), Z (k, z), G (m, k), f0 (m,), each strict level's max |J q̈ − (f* − J̇v)|
    (n_s,), the wrenches G τ + f0 (m,) (9)): one array to hand to Python, not ten); status ≠ 0
    (:data:`STATUS`): the outputs are not meaningful and the reference path builds the step. W⁺ is
    formed inside (:func:`pinv_null`) and not returned: step 6 forms its own over the free joints."""
    nv = A.shape[0]
    k = nv - nb
    rs = lev[lev.shape[0] - 1]
    st, Phi, AJ, Lc, JcbarT, mu_c, p_c, qdd0 = contact_terms(A, b, g, Jc, dJc, nb, tree)
    e1 = np.zeros(0)
    if st:
        return st, np.zeros(k), 0, 0.0, qdd0, 0.0, 0, 0, e1
    st, Z = null_basis(Jc, nb)
    if st:
        return st, np.zeros(k), 0, 0.0, qdd0, 0.0, 0, 0, e1
    nz = Z.shape[1]
    m, n_s = Jc.shape[0], lev.shape[0] - 1
    o = np.cumsum(np.array([0, k * k, nv * k, rs * k, rs, nv, k * nz, m * k, m, n_s, m]))
    out = np.empty(o[-1])
    W = out[o[0]:o[1]].reshape((k, k))
    PhiS = out[o[1]:o[2]].reshape((nv, k))
    X = out[o[2]:o[3]].reshape((rs, k))
    F = out[o[3]:o[4]]
    PhiS[:] = Phi[:, nb:]
    W[:] = Phi[nb:, nb:]  # (27): S Φ Sᵀ, Φ symmetric
    out[o[4]:o[5]] = qdd0
    out[o[5]:o[6]] = Z.ravel()
    Y0 = np.zeros((0, k))  # the first level's J Φ Sᵀ where X W⁺ Xᵀ = Λ (motion_torque)
    for i in range(lev.shape[0] - 1):
        a, z = lev[i], lev[i + 1]
        # Y and ``clear`` are read of the first level only (the others are not asked: task_rcond < 0)
        Xi, Fi, Yi, clear = level_terms(Phi, AJ, Lc, dJc, b, g, np.ascontiguousarray(Jt[a:z]), np.zeros(z - a),
                                        rt[a:z], nb, rcond[0] if i == 0 else -1.0)
        X[a:z] = Xi
        F[a:z] = Fi
        if i == 0 and clear and nz == m - nb:
            # the contacts fix the base: rank Φ = nv − m = rank W, Φ Sᵀ W⁺ S Φ = Φ, so X W⁺ Xᵀ =
            # Λ (J Φ Jᵀ) Λ = Λ and (29) is X# = W⁺ Xᵀ Λ⁺ = W⁺ Y0ᵀ on range(Λ) (module docstring)
            Y0 = Yi
    st, Wp = pinv_null(W, Z, rank_tol)
    G = out[o[6]:o[7]].reshape((m, k))
    G[:] = -JcbarT[:, nb:]  # (9)
    f0 = out[o[7]:o[8]]
    f0[:] = mu_c + p_c
    if st:
        return st, np.zeros(k), 0, 0.0, qdd0, 0.0, 0, nz, out
    tau = motion_torque(Wp, Z, X, F, lev, PhiS, qdd0, Jt, np.zeros(rt.shape[0]), rt, post, G, f0, Cf, tf, Ci,
                        rcond[0], rcond[1], rcond[2], Y0)
    n_active, err = 0, 0.0
    if iprm[0]:
        tau, n_active, err = clamp(C, d, fz_col, G, f0, W, tau, X, rcond[4], rcond[5], iprm[1], rcond[6],
                                   rcond[7], rcond[3])
    qdd = PhiS @ tau + qdd0  # (10)
    out[o[9]:o[10]] = G @ tau + f0  # (9): the expected wrenches at τ
    errs = out[o[8]:o[9]]  # each strict level's max |J q̈ + J̇v − f*|, and max |f* − J̇v|
    errs[:] = 0.0
    Jq = rows_matmul(Jt[:rs], qdd.reshape((nv, 1)))  # (r_s, 1)
    scale = 0.0
    for i in range(lev.shape[0] - 1):
        for j in range(lev[i], lev[i + 1]):
            errs[i] = max(errs[i], abs(Jq[j, 0] - rt[j]))
            scale = max(scale, abs(rt[j]))
    n_over = 0
    for j in range(k):
        if not np.isfinite(tau[j]):
            n_over = -1
            break
        if abs(tau[j]) > tau_max[j]:
            n_over += 1
    return 0, tau, n_active, err, qdd, scale, n_over, nz, out


def unpack_terms(out: np.ndarray, nv: int, k: int, m: int, rs: int, nz: int) -> tuple[np.ndarray, ...]:
    """(W (k, k), PhiS (nv, k), X (r_s, k), F (r_s,), q̈0 (nv,), Z (k, z), G (m, k), f0 (m,), the
    strict levels' errors (n_s,), the wrenches f = G τ + f0 at the returned τ (m,)): views of
    :func:`first_solve`'s flat terms array."""
    sizes = (k * k, nv * k, rs * k, rs, nv, k * nz, m * k, m)
    views, a = [], 0
    for size in sizes:
        views.append(out[a:a + size])
        a += size
    W, PhiS, X, F, qdd0, Z, G, f0 = views
    n = out.shape[0]
    return (W.reshape(k, k), PhiS.reshape(nv, k), X.reshape(rs, k), F, qdd0, Z.reshape(k, nz), G.reshape(m, k), f0,
            out[a:n - m], out[n - m:])


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels for the types the controller passes."""
    nv, m, nb = 8, 6, 6
    rng = np.random.default_rng(0)
    B = rng.standard_normal((nv, nv))
    A = B @ B.T + nv * np.eye(nv)
    Jc = rng.standard_normal((m, nv))
    z = np.zeros(nv)
    chain = np.array([np.arange(nv) - 1, np.full(nv, nv)])  # a chain: every row the parent of the next
    st, Phi, AJ, Lc, JcbarT, mu_c, p_c, qdd0 = contact_terms(A, z, z, Jc, np.zeros(m), nb, chain)
    level_terms(Phi, AJ, Lc, np.zeros(m), z, z, np.ones((1, nv)), np.zeros(1), np.zeros(1), nb)
    level_terms(Phi, AJ, Lc, np.zeros(m), z, z, np.ones((1, nv)), np.zeros(1), np.zeros(1), nb, 1e-6)
    W = np.ascontiguousarray(Phi[nb:, nb:])
    k = nv - nb
    _, Wp, Z = w_pinv(W, Jc, nb, 1e-8)
    free = np.ones(k, dtype=np.bool_)
    free[0] = False
    for fr in (free, np.ones(k, dtype=np.bool_)):
        restricted_null(Z, fr)
    X, F, PhiS = np.ones((1, k)), np.ones(1), np.ascontiguousarray(Phi[:, nb:])
    G, f0 = -np.ascontiguousarray(JcbarT[:, nb:]), mu_c + p_c
    Cc = np.vstack([np.eye(m), -np.eye(m)])
    for Xc in (X, np.zeros((0, k))):
        clamp(Cc, -np.ones(2 * m), np.zeros(2 * m, dtype=np.int64), G, f0, W, np.zeros(k), Xc, 0.0, 1e-6, 8,
              1e-9, 1e-6, 1e-9)
    for npost in (0, 1):
        motion_torque(Wp, Z, X, F, np.array([0, 1]), PhiS, qdd0, np.ones((npost, nv)), np.zeros(npost),
                      np.zeros(npost), np.zeros((npost, 3), dtype=np.int64), G, f0, np.ones((npost, m)),
                      np.zeros(npost), np.ones((npost, m)), 1e-6, 1e-8, 1e-8)
    Jt = np.ones((2, nv))
    rcond = np.array([1e-6, 1e-8, 1e-8, 1e-9, 0.0, 1e-6, 1e-9, 1e-6])
    first_solve(A, z, z, Jc, np.zeros(m), nb, Jt, np.ones(2), np.array([0, 1]), np.array([[1, 2, 0]]),
                np.zeros((0, m)), np.zeros(0), np.zeros((0, m)), Cc, -np.ones(2 * m), np.zeros(2 * m, dtype=np.int64),
                1e-8, rcond, np.array([1, 8]), np.ones(k), chain)


def restricted_pinv(W_f: np.ndarray, Z: np.ndarray, free: np.ndarray, rank_tol: float):
    """(W_f⁺ (k_f, k_f), Z_f (k_f, z_f)) of a saturation pass's W_f over the ``free`` joints (bool
    (k,)) from the full W's null basis Z (k, z) (:func:`restricted_null`, :func:`pinv_null`), or
    None when the kernel leaves it to ``wbc.linalg.pinv_sym``."""
    st, Zf = restricted_null(Z, free)
    if st:
        return None
    st, Wp = pinv_null(np.ascontiguousarray(W_f), Zf, rank_tol)
    return None if st else (Wp, Zf)
