"""The compiled dense linear algebra (``wbc.linalg_compiled``, ``wbc.linalg_qr``) against
numpy/LAPACK and ``wbc.linalg`` on seeded random matrices: each shortcut (a Householder QR by loops, a QR
pseudo-inverse, a Cholesky weighted inverse) where it applies, and the decomposition it falls
back to (SVD, eigh) where a spectrum sits at the cut, with the same result as the reference."""

from __future__ import annotations

import numpy as np
import pytest

from wbc import linalg
from wbc import linalg_compiled as lc
from wbc import linalg_qr as lq

SEEDS = range(4)


def _spd(rng, n: int, cond: float = 1e3) -> np.ndarray:
    """A random SPD (n, n) with eigenvalues log-spaced over ``cond``."""
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * np.logspace(0, -np.log10(cond), n)) @ Q.T


@pytest.mark.parametrize("seed", SEEDS)
def test_cholesky_inverse_equals_numpy(seed):
    rng = np.random.default_rng(seed)
    M = _spd(rng, 38, 1e5)
    L = np.empty_like(M)
    dmin, dmax = lc.chol(M, L)
    np.testing.assert_allclose(L, np.linalg.cholesky(M), atol=1e-12 * np.abs(L).max())
    d = np.diag(np.linalg.cholesky(M))
    assert np.isclose(dmin, d.min()) and np.isclose(dmax, d.max())
    np.testing.assert_allclose(lc.tri_inverse(L), np.linalg.inv(L), atol=1e-10 * np.abs(np.linalg.inv(L)).max())
    Mi = lc.chol_inverse(L)
    assert np.array_equal(Mi, Mi.T)
    ref = np.linalg.inv(M)
    np.testing.assert_allclose(Mi, ref, atol=1e-9 * np.abs(ref).max())
    bad = M.copy()
    bad[3, 3] = -1.0
    assert lc.chol(bad, L)[0] == 0.0


@pytest.mark.parametrize("seed", range(4))
def test_small_solve_equals_numpy(seed):
    """Gaussian elimination with partial pivoting against LAPACK's: a random 6×6, one whose first
    pivot is zero (a pivot row swap needed), a strided (transposed view) matrix, and an exactly
    singular one (False, x untouched)."""
    rng = np.random.default_rng(seed)
    A, b = rng.standard_normal((6, 6)), rng.standard_normal(6)
    A[0, 0] = 0.0 if seed % 2 else A[0, 0]
    for M in (A, rng.standard_normal((6, 9))[:, :6].T):
        x = np.empty(6)
        assert lc.solve_small(M, b, x)
        np.testing.assert_allclose(x, np.linalg.solve(M, b), rtol=1e-10, atol=1e-12)
    S = A.copy()
    S[3] = 2.0 * S[1]
    x = np.full(6, 7.0)
    assert not lc.solve_small(S[:, [0, 1, 2, 3, 4, 4]], b, x) and np.all(x == 7.0)


@pytest.mark.parametrize("seed", range(3))
def test_inverse_eigenvalue_bound_brackets_the_smallest(seed):
    """inv_eig_low(B) = 1/min(‖B‖_F, ‖B‖_∞) lies between 1/(√n λ_max(B)) and 1/λ_max(B): a lower
    bound of B⁻¹'s smallest eigenvalue, within √n of it (a PSD B, and a singular one)."""
    rng = np.random.default_rng(seed)
    for rank in (9, 5):
        C = rng.standard_normal((9, rank))
        B = C @ C.T
        top = np.linalg.eigvalsh(B)[-1]
        low = lc.inv_eig_low(B)
        assert 1.0 / (3.0 * top) * (1 - 1e-12) <= low <= 1.0 / top * (1 + 1e-12)
    assert lc.inv_eig_low(np.zeros((3, 3))) == pytest.approx(1e300)


@pytest.mark.parametrize("seed", range(3))
def test_the_bounds_norms_equal_numpy(seed):
    """fro_norm, psd_top_bound and inv_eig_low (sums in any order, no temporaries) against numpy's
    norms, on square, wide and strided (sliced) matrices."""
    rng = np.random.default_rng(seed)
    for X in (rng.standard_normal((7, 7)), rng.standard_normal((3, 11)), rng.standard_normal((12, 12))[2:9, 1:6]):
        assert lc.fro_norm(X) == pytest.approx(np.linalg.norm(X), rel=1e-13)
    C = rng.standard_normal((8, 8))
    G = C @ C.T
    assert lc.psd_top_bound(G) == pytest.approx(min(np.trace(G), np.abs(G).sum(axis=1).max()), rel=1e-13)
    assert lc.inv_eig_low(G) == pytest.approx(1.0 / min(np.linalg.norm(G), np.abs(G).sum(axis=1).max()), rel=1e-13)


@pytest.mark.parametrize("seed", range(3))
def test_cholesky_solve_in_place_equals_numpy(seed):
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((12, 12))
    M = B @ B.T + 1e-3 * np.eye(12)
    L = np.empty((12, 12))
    assert lc.chol(M, L)[0] > 0.0
    b = rng.standard_normal(12)
    x = b.copy()
    lc.chol_solve_inplace(L, x)
    np.testing.assert_allclose(x, np.linalg.solve(M, b), rtol=1e-9, atol=1e-9 * np.abs(x).max())


@pytest.mark.parametrize("seed", SEEDS)
def test_row_products_equal_numpy(seed):
    rng = np.random.default_rng(seed)
    J = rng.standard_normal((12, 38))
    J[:, rng.choice(38, 20, replace=False)] = 0.0  # structural zeros, skipped
    M = rng.standard_normal((38, 38))
    np.testing.assert_allclose(lc.rows_matmul(J, M), J @ M, atol=1e-12 * np.abs(J @ M).max())
    S = _spd(rng, 38)
    B = rng.standard_normal((6, 6))
    A = rng.standard_normal((6, 38))
    C = (B @ B.T) @ A  # Aᵀ C symmetric
    out = lc.sym_sub_product(S, A, C)
    assert np.array_equal(out, out.T)
    np.testing.assert_allclose(out, S - A.T @ C, atol=1e-12 * np.abs(S - A.T @ C).max())


@pytest.mark.parametrize("shape", [(12, 6), (32, 6), (6, 4), (5, 5)])
@pytest.mark.parametrize("seed", SEEDS)
def test_householder_qr_equals_numpy(shape, seed):
    """A = Q R with Q's columns orthonormal, R upper triangular and equal to numpy's up to the
    signs of its rows; the complete Q's trailing columns span null(Aᵀ)."""
    m, n = shape
    A = np.random.default_rng(seed).standard_normal(shape)
    R, V, beta = lq.householder(A)
    Q = lq.q_columns(V, beta, 0, m)
    np.testing.assert_allclose(Q.T @ Q, np.eye(m), atol=1e-14 * m)
    np.testing.assert_allclose(Q[:, :n] @ R, A, atol=1e-13 * np.abs(A).max())
    Rn = np.linalg.qr(A)[1]
    np.testing.assert_allclose(np.abs(R), np.abs(Rn), atol=1e-12 * np.abs(Rn).max())
    assert np.allclose(np.tril(R, -1), 0.0)
    np.testing.assert_allclose(A.T @ lq.q_columns(V, beta, n, m), 0.0, atol=1e-13 * np.abs(A).max())
    if m > n:
        N = lq.left_null(A)
        assert N.shape == (m, m - n)
        np.testing.assert_allclose(N.T @ N, np.eye(m - n), atol=1e-13)
        np.testing.assert_allclose(A.T @ N, 0.0, atol=1e-13 * np.abs(A).max())


@pytest.mark.parametrize("seed", SEEDS)
def test_householder_thin_q_of_an_ill_conditioned_basis(seed):
    """The first columns of the Householder QR's complete Q, and two Cholesky-QR passes where Y is
    well-conditioned (the null(W) bases of the analytic kernel): orthonormal to round-off and
    spanning range(Y) (Y = Q Qᵀ Y to round-off), the Householder one also at κ(Y) = 1e8, where
    Y R⁻¹ is orthonormal to only ≈ 1e-8 (and range(Y) itself is known to ≈ ε κ: there the
    projector is held to numpy's QR to 1e-7)."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((32, 6)))
    Vt, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    for cond in (1e1, 1e8):
        Y = (U * np.logspace(0, -np.log10(cond), 6)) @ Vt
        _, V, beta = lq.householder(Y)
        Q = lq.q_columns(V, beta, 0, 6)
        np.testing.assert_allclose(Q.T @ Q, np.eye(6), atol=1e-14)
        np.testing.assert_allclose(Q @ (Q.T @ Y), Y, atol=1e-14 * np.abs(Y).max())
        P = U @ U.T if cond < 1e3 else (lambda Qn: Qn @ Qn.T)(np.linalg.qr(Y)[0])
        np.testing.assert_allclose(Q @ Q.T, P, atol=1e-12 if cond < 1e3 else 1e-7)
        Y1 = Y @ np.linalg.inv(np.linalg.qr(Y)[1])  # Y R⁻¹: not orthonormal to 1e-14 at κ = 1e8
        assert cond < 1e3 or np.abs(Y1.T @ Y1 - np.eye(6)).max() > 1e-12
        ok, Qc = lq.chol_qr(np.ascontiguousarray(Y))  # two Cholesky-QR passes: only the well-conditioned one
        assert ok == (cond < 1e3)
        if ok:
            np.testing.assert_allclose(Qc.T @ Qc, np.eye(6), atol=1e-14)
            np.testing.assert_allclose(Qc @ Qc.T, P, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_upper_inverse_equals_numpy(seed):
    """R⁻¹ of an upper triangular R (with structural zeros above the diagonal, which it skips)
    equals numpy's inverse; a zero pivot gives inf/NaN, not an exception."""
    rng = np.random.default_rng(seed)
    R = np.triu(rng.standard_normal((29, 29))) + 4.0 * np.eye(29)
    R[np.triu(rng.random((29, 29)) < 0.3, 1)] = 0.0
    ref = np.linalg.inv(R)
    Ri = lq.upper_inverse(R)
    np.testing.assert_allclose(Ri, ref, atol=1e-13 * np.abs(ref).max())
    assert np.array_equal(Ri, np.triu(Ri))
    S = R.copy()
    S[5, 5] = 0.0
    assert not np.all(np.isfinite(lq.upper_inverse(S)))


@pytest.mark.parametrize("seed", SEEDS)
def test_pivoted_householder_reveals_the_rank(seed):
    """A[:, piv] = Q [R; 0] with |R[j, j]| non-increasing; a rank-4 A (18, 12) shows it in R's
    trailing block (zero to round-off), which the unpivoted QR does not (its small pivots sit
    where the dependent columns are)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((18, 4)) @ rng.standard_normal((4, 12))
    R, V, beta, piv = lq.householder_pivoted(A)
    assert sorted(piv) == list(range(12))
    Q = lq.q_columns(V, beta, 0, 12)
    np.testing.assert_allclose(Q @ R, A[:, piv], atol=1e-13 * np.abs(A).max())
    d = np.abs(np.diag(R))
    assert np.all(d[1:] <= d[:-1] * (1 + 1e-12))
    assert np.abs(R[4:, 4:]).max() < 1e-13 * d[0] < d[3]


def _null_projector(M, rtol):
    """The projector on null(M) by numpy's SVD, the rank counted as ``null_space`` counts it."""
    _, s, Vt = np.linalg.svd(M)
    N = Vt[int(np.sum(s > rtol * s[0])):].T
    return N @ N.T, N.shape[1]


@pytest.mark.parametrize("seed", SEEDS)
def test_null_space_equals_the_svd_basis(seed):
    """null(M) of M (p, n): orthonormal, M N = 0, the SVD's dimension and projector, where the
    rank is clear (full row rank; structurally deficient rows like the QP's internal-force stack,
    where each contact's 3 projector rows have rank 2: the pivoted QR) and where a singular value
    sits at the cut (the SVD fallback decides as numpy's SVD does, on either side of it)."""
    rng = np.random.default_rng(seed)
    rtol = 1e-9
    full = rng.standard_normal((12, 18))
    stack = np.zeros((12, 18))  # 6 base rows over every column, then 2 contacts' projector blocks
    stack[:6] = rng.standard_normal((6, 18))
    for k, c0 in enumerate((3, 9)):
        u = rng.standard_normal(3)
        stack[6 + 3 * k : 9 + 3 * k, c0 : c0 + 3] = np.eye(3) - np.outer(u, u) / (u @ u)
    U, _ = np.linalg.qr(rng.standard_normal((8, 8)))
    Vt, _ = np.linalg.qr(rng.standard_normal((14, 14)))
    cases = [full, stack] + [np.ascontiguousarray((U * s) @ Vt[:8])
                             for s in (np.r_[np.ones(7), 1.2e-9], np.r_[np.ones(7), 0.8e-9])]
    dims = []
    for k, M in enumerate(cases):
        N = lq.null_space(M, rtol)
        P, dim = _null_projector(M, rtol)
        dims.append(N.shape[1])
        assert N.shape == (M.shape[1], dim)
        np.testing.assert_allclose(N.T @ N, np.eye(dim), atol=1e-13)
        np.testing.assert_allclose(N @ N.T, P, atol=1e-10)
        if k < 2:  # a clear rank: M N = 0, by the QR (another basis of the same space than the SVD's)
            np.testing.assert_allclose(M @ N, 0.0, atol=1e-13 * np.abs(M).max())
            assert np.abs(N - np.linalg.svd(M)[2][M.shape[1] - dim :].T).max() > 1e-3
    assert dims == [6, 8, 6, 7]  # the cut decides the last two: 1.2e-9 kept, 0.8e-9 dropped
    # a small singular value far above round-off but below the cut (3e-8 kept, 1e-10 dropped at
    # rtol 1e-9): not an exact dependency, so the SVD decides (a QR's basis would be off by 1e-10/3e-8)
    Us, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    Vs, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    M = np.ascontiguousarray((Us * np.array([1.0, 3e-8, 1e-10])) @ Vs[:3])
    P, dim = _null_projector(M, rtol)
    N = lq.null_space(M, rtol)
    assert N.shape[1] == dim == 4
    np.testing.assert_allclose(N @ N.T, P, atol=1e-12)
    assert lq.null_space(np.zeros((0, 5)), rtol).shape == (5, 5)  # no rows: everything is free


@pytest.mark.parametrize("shape", [(4, 6), (6, 4), (6, 6)])
@pytest.mark.parametrize("seed", SEEDS)
def test_pinv_equals_the_svd_pseudo_inverse(shape, seed):
    """Full rank: the QR shortcut, numpy's pinv; a singular value at the cut, or below it (rank
    deficient): the SVD path, the same as wbc.linalg.pinv; ``ref`` (a larger reference) honoured."""
    rng = np.random.default_rng(seed)
    U, _ = np.linalg.qr(rng.standard_normal((shape[0], shape[0])))
    Vt, _ = np.linalg.qr(rng.standard_normal((shape[1], shape[1])))
    p = min(shape)
    for s in (np.logspace(0, -3, p), np.r_[np.ones(p - 1), 1e-12], np.r_[np.ones(p - 1), 2e-8]):
        M = np.ascontiguousarray((U[:, :p] * s) @ Vt[:p])
        ok, _ = lq.qr_pinv(M, 1e-8, -1.0)
        assert ok == (s.min() > 1e-7)  # the shortcut only where every value clearly clears the cut
        for ref in (-1.0, 10.0):
            mine = lq.pinv(M, 1e-8, ref)
            want = linalg.pinv(M, 1e-8, None if ref < 0 else ref)
            np.testing.assert_allclose(mine, want, atol=1e-9 * max(1.0, np.abs(want).max()))


@pytest.mark.parametrize("shape", [(18, 12), (6, 6), (4, 6)])
@pytest.mark.parametrize("seed", SEEDS)
def test_qr_lstsq_is_the_pseudo_inverse_solution(shape, seed):
    """qr_lstsq: M⁺ b (numpy's lstsq) where M is tall and every singular value clearly clears the
    cut (qr_pinv's test); refused (ok False) at a value near or below the cut and for a wide M."""
    rng = np.random.default_rng(seed)
    m, n = shape
    U, _ = np.linalg.qr(rng.standard_normal((m, m)))
    Vt, _ = np.linalg.qr(rng.standard_normal((n, n)))
    p = min(shape)
    b = rng.standard_normal(m)
    for s in (np.logspace(0, -3, p), np.r_[np.ones(p - 1), 2e-8], np.r_[np.ones(p - 1), 1e-13]):
        M = np.ascontiguousarray((U[:, :p] * s) @ Vt[:p])
        ok, x = lq.qr_lstsq(M, b, 1e-8)
        assert ok == (m >= n and s.min() > 1e-7), s.min()
        if ok:
            want = np.linalg.lstsq(M, b, rcond=None)[0]
            np.testing.assert_allclose(x, want, rtol=1e-10, atol=1e-10 * np.abs(want).max())
            np.testing.assert_allclose(x, lq.pinv(M, 1e-8, -1.0) @ b, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("seed", SEEDS)
def test_weighted_inverse_equals_wbc_linalg(seed):
    """X# = M⁻¹Xᵀ (X M⁻¹ Xᵀ)⁺: the Cholesky shortcut where every eigenvalue clears the cut, eigh
    where one sits at it or below (a repeated row), both equal to wbc.linalg.weighted_inverse."""
    rng = np.random.default_rng(seed)
    Minv = _spd(rng, 32, 1e4)
    X = rng.standard_normal((6, 32))
    Xr = X.copy()
    Xr[5] = Xr[4] * (1 + 1e-12)  # a (numerically) repeated row: one eigenvalue at round-off
    for Xc, ref in ((X, -1.0), (X, 1e3), (Xr, -1.0)):
        mine = lc.weighted_inverse(np.ascontiguousarray(Xc), Minv, 1e-9, ref)
        want = linalg.weighted_inverse(Xc, Minv, 1e-9, None if ref < 0 else ref)
        np.testing.assert_allclose(mine, want, atol=1e-9 * np.abs(want).max())


@pytest.mark.parametrize("seed", SEEDS)
def test_weighted_inverse_top_equals_wbc_linalg_with_top_eig(seed):
    """A lower level's X# relative to the unprojected rows' largest eigenvalue (``top_eig``): a
    level the one above leaves room for (the Cholesky shortcut, the top bounded), and one it
    leaves (almost) no room for (eigh with the exact top: a zero inverse, not round-off's)."""
    rng = np.random.default_rng(seed)
    Minv = _spd(rng, 32, 1e4)
    X1 = rng.standard_normal((6, 32))
    N = np.eye(32) - linalg.weighted_inverse(X1, Minv) @ X1  # the first level's null space
    for X2 in (rng.standard_normal((3, 32)), X1[:3] + 1e-9 * rng.standard_normal((3, 32))):
        Xh = np.ascontiguousarray(X2 @ N)
        mine = lc.weighted_inverse_top(Xh, Minv, 1e-6, X2 @ Minv @ X2.T)
        want = linalg.weighted_inverse(Xh, Minv, 1e-6, linalg.top_eig(X2, Minv))
        np.testing.assert_allclose(mine, want, atol=1e-9 * max(1.0, np.abs(want).max()))


def _dependent_rows(rng, n: int, rank: int, k: int = 20, cond: float = 1e3) -> np.ndarray:
    """X (n, k) of rank ``rank``: its last n − rank rows exact combinations of the first ones (a task
    level whose rows depend on each other), X Xᵀ's nonzero eigenvalues spread over ``cond``."""
    X = np.linalg.qr(rng.standard_normal((k, rank)))[0].T * np.logspace(0, -0.5 * np.log10(cond), rank)[:, None]
    return np.vstack([X, rng.standard_normal((n - rank, rank)) @ X])


@pytest.mark.parametrize("seed", SEEDS)
def test_pivoted_pseudo_inverse_equals_the_eigen_one(seed):
    """A PSD matrix of exactly dependent rows: the pivoted-Cholesky pseudo-inverse (no
    eigen-decomposition) keeps the same eigenvalues as ``wbc.linalg``'s eigh cut and equals its
    pseudo-inverse; a spectrum with a value between round-off and the cut (or at the cut) is left
    to the eigen-decomposition (``ok`` False); full-rank and dependent inputs of ``spd_inverse``
    and ``weighted_inverse`` equal the reference's."""
    rng = np.random.default_rng(seed)
    for n, rank in ((9, 8), (15, 13), (6, 6)):
        X = _dependent_rows(rng, n, rank)
        G = X @ X.T
        w = np.linalg.eigvalsh(G)
        ok, B = lc.psd_pinv_clear(G, 1e-8, w[-1], w[-1])
        assert ok and B.shape == (n, rank)
        _, want = linalg.spd_inverse_solve(G, np.eye(n), 1e-8)
        np.testing.assert_allclose(B @ B.T, want, atol=1e-10 * np.abs(want).max())
        inv, how = lc.spd_inverse(G, 1e-8, 0.0)
        np.testing.assert_allclose(inv, want, atol=1e-10 * np.abs(want).max())
        assert rank == n or how == 1  # dependent rows: the clear deficiency, not the eigen-decomposition
    Q = np.linalg.qr(rng.standard_normal((8, 8)))[0]
    for small in (1e-11, 1e-8, 3e-8):  # below the cut but above round-off; at it; just above it
        G = (Q * np.r_[np.ones(7), small]) @ Q.T
        assert not lc.psd_pinv_clear(G, 1e-8, 1.0, 1.0)[0]
        _, want = linalg.spd_inverse_solve(G, np.eye(8), 1e-8)
        np.testing.assert_allclose(lc.spd_inverse(G, 1e-8, 0.0)[0], want, atol=1e-9 * np.abs(want).max())
    Minv = _spd(rng, 32, 1e4)
    X = _dependent_rows(rng, 9, 7, 32)
    mine = lc.weighted_inverse(X, Minv, 1e-6, -1.0)
    want = linalg.weighted_inverse(X, Minv, 1e-6)
    np.testing.assert_allclose(mine, want, atol=1e-10 * np.abs(want).max())
    assert np.linalg.matrix_rank(mine, 1e-8 * np.abs(mine).max()) == 7


@pytest.mark.parametrize("name", ["talos", "g1", "icub", "talos_full"])
def test_tree_inverse_equals_pinocchio_and_numpy(name):
    """A⁻¹ along the kinematic tree (Featherstone's LTL) against pinocchio's own sparse Cholesky
    (``pin.cholesky.computeMinv``) and numpy's dense inverse, at seeded states; a joint left with
    no inertia is reported (``ok`` False), never inverted."""
    import pinocchio as pin

    import wbc

    r = wbc.load_robot(name)
    rng = np.random.default_rng(7)
    for _ in range(3):
        q = r.q_nominal.copy()
        q[r.nq - r.na:] += rng.uniform(-0.3, 0.3, r.na)
        r.update(q, rng.standard_normal(r.nv))
        ok, Ainv = lc.tree_inverse(r.A, r.dof_tree[0], r.dof_tree[1])
        assert ok and np.array_equal(Ainv, Ainv.T)
        pin.cholesky.decompose(r.model, r.data)
        for want in (pin.cholesky.computeMinv(r.model, r.data), np.linalg.inv(r.A)):
            np.testing.assert_allclose(Ainv, want, atol=1e-12 * np.abs(want).max())
    bad = r.A.copy()
    j = r.nv - 1  # a leaf joint: its row and column zeroed (a massless link, no armature)
    bad[j, :] = bad[:, j] = 0.0
    assert not lc.tree_inverse(bad, r.dof_tree[0], r.dof_tree[1])[0]
    bad[j, j] = 1e-14 * np.abs(r.A).max()  # not zero, but far below INERTIA_RCOND's pivot test
    assert not lc.tree_inverse(bad, r.dof_tree[0], r.dof_tree[1])[0]


@pytest.mark.parametrize("seed", SEEDS)
def test_pinv_between_bounds_equals_the_exact_cut(seed):
    """A cut reference known only within bounds: where every singular value is clear of the cut's
    range (one at round-off, the others well above), one SVD gives ``wbc.linalg.pinv`` at the exact
    reference; a value inside the range is left to the exact cut (``ok`` False)."""
    rng = np.random.default_rng(seed)
    U = np.linalg.qr(rng.standard_normal((4, 4)))[0]
    Vt = np.linalg.qr(rng.standard_normal((6, 6)))[0][:4]
    ref = 3.0
    for s, clear in ((np.array([2.0, 1.0, 0.5, 1e-17]), True), (np.array([2.0, 1.0, 2.5e-8, 0.0]), False)):
        M = np.ascontiguousarray((U * s) @ Vt)
        ok, P = lq.pinv_between(M, 1e-8, ref / 2, ref * 2)
        assert ok == clear
        if ok:
            want = linalg.pinv(M, 1e-8, ref)
            np.testing.assert_allclose(P, want, atol=1e-12 * np.abs(want).max())
