"""The analytic controller's compiled fast path (``wbc.controllers.analytic_kernel``) against the
reference path (``AnalyticController(fast=False)``: ``wbc.dynamics`` and an eigen-decomposition
W⁺), and step 6's release of fixed joints.

Independent references: numpy's ``pinv`` (SVD) and an SVD null space for W⁺ and null(W) on random
inertias and contact Jacobians; explicit inverses for the contact terms; pinocchio's KKT contact
dynamics (``test_analytic._pin_dynamics``) for the achieved task accelerations and wrenches.

Torque equality: |τ_fast − τ_ref| <= 1e-9 · (1 + max|τ_ref|) N·m. The reference's own W⁺ comes
from eigh(W), whose null-space basis is accurate to ≈ ε·λmax/λmin (Talos in double support:
λmax/λmin ≈ 4.6e4), and its reaction-force control inverts W + 1e-6·trace(W)/k·I (condition ≈ 3e7):
at a state where that clamp acts and many joints then saturate, the reference itself moves by more
than that bound when W is perturbed at round-off (``_perturbed_reference``); there the fast path
is held to 10 times the reference's own move, and the number of such states is recorded.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_analytic import _feet, _report, _state, _tasks
from test_analytic_limits import _errors, _limits

import wbc
from wbc.contacts import stack_terms
from wbc.controllers import analytic as analytic_module
from wbc.controllers.analytic import AnalyticController, PlainAnalyticController
from wbc.controllers.analytic_kernel import (
    RANK_MARGIN,
    STATUS,
    contact_terms,
    level_terms,
    motion_torque,
    null_basis,
    pinv_null,
    restricted_null,
    w_pinv,
)
from wbc.controllers.analytic_posture import WOODBURY_C_MAX, lstsq_fixed, lstsq_null
from wbc.dynamics import contact_dynamics, task_dynamics

ROBOTS = ("talos", "g1")
SEEDS = tuple(range(8))
TOL = 1e-9  # relative to 1 + max|τ| [-]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> wbc.RobotModel:
    return wbc.load_robot(request.param)


def _random_system(seed: int, nv: int = 20, m: int = 12, nb: int = 6):
    """A random SPD inertia A (nv, nv), a contact Jacobian Jc (m, nv) and W = S Φ Sᵀ (27) with
    Φ = A⁻¹ − A⁻¹Jcᵀ (Jc A⁻¹ Jcᵀ)⁻¹ Jc A⁻¹ by explicit inverses."""
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((nv, nv))
    A = B @ B.T / nv + np.eye(nv)
    Jc = rng.standard_normal((m, nv))
    Ai = np.linalg.inv(A)
    Phi = Ai - Ai @ Jc.T @ np.linalg.inv(Jc @ Ai @ Jc.T) @ Jc @ Ai
    W = np.ascontiguousarray(0.5 * (Phi[nb:, nb:] + Phi[nb:, nb:].T))
    return A, Jc, Ai, Phi, W


W_CASES = [(s, m) for m in (9, 12) for s in range(5)] + [(0, 6), (2, 6), (3, 6)]


@pytest.mark.parametrize("seed, m", W_CASES)
def test_w_pinv_equals_numpy_pinv_and_null_space(seed, m):
    """W⁺ = (W + ZZᵀ)⁻¹ − ZZᵀ equals numpy's SVD pinv; Z spans null(W), of dimension m − 6 (the
    null space of Jc,bᵀ mapped by Jc,uᵀ), orthonormal. (m = 6 with seeds 1 and 4: a random, nearly
    singular 6×6 Jc,b leaves W with λmin/λmax ≈ 5e-7 and 3e-6, which the kernel's margin refers to
    the reference: ``test_w_pinv_flags_a_spectrum_near_the_threshold``.)"""
    nb = 6
    _, Jc, _, _, W = _random_system(seed, m=m, nb=nb)
    st, Wp, Z = w_pinv(W, np.ascontiguousarray(Jc), nb, 1e-8)
    assert STATUS[st] == "ok"
    assert Z.shape == (W.shape[0], m - nb)
    np.testing.assert_allclose(Z.T @ Z, np.eye(m - nb), atol=1e-12)
    ref = np.linalg.pinv(W, rcond=1e-8, hermitian=False)
    np.testing.assert_allclose(Wp, ref, atol=1e-9 * np.abs(ref).max())
    # null(W) from an SVD of W itself: the same subspace
    U, s, _ = np.linalg.svd(W)
    null = U[:, s <= 1e-10 * s[0]]
    assert null.shape[1] == m - nb
    np.testing.assert_allclose(Z @ Z.T, null @ null.T, atol=1e-9)


def test_w_pinv_flags_a_spectrum_near_the_threshold():
    """A rank_tol inside W's kept spectrum, or one whose threshold rank_tol·λmax is within the kernel's
    margin (RANK_MARGIN) of the smallest kept eigenvalue: status 4 (the reference's eigh decides),
    not a wrong W⁺. A threshold clearly below it: status 0 and numpy's pinv with the same cut."""
    for seed in range(5):
        _, Jc, _, _, W = _random_system(seed)
        Jc = np.ascontiguousarray(Jc)
        w = np.linalg.eigvalsh(W)  # w[:6]: null(W) (m − 6 internal directions)
        assert np.all(np.abs(w[:6]) < 1e-9 * w[-1]) and w[6] > 1e-6 * w[-1]
        for tol in (w[7] / w[-1], w[6] / w[-1] / RANK_MARGIN, w[6] / w[-1] / RANK_MARGIN * 0.99):
            assert STATUS[w_pinv(W, Jc, 6, float(tol))[0]] == "W's spectrum too close to rank_tol"
        tol = float(w[6] / w[-1] * 1e-3)
        st, Wp, _ = w_pinv(W, Jc, 6, tol)
        assert st == 0
        np.testing.assert_allclose(Wp, np.linalg.pinv(W, rcond=1e-6, hermitian=True), atol=1e-9 * np.abs(Wp).max())


@pytest.mark.parametrize("seed", range(4))
def test_lstsq_null_equals_numpy_pinv(seed):
    """The posture's least-squares torque of a saturation pass (``lstsq_null``: Y = W's free columns,
    its null space known) equals numpy's pinv(Y, rcond) r, on W of random systems with some joints
    fixed; a cut inside Y's spectrum is flagged (ok False), not answered."""
    _, Jc, _, _, W = _random_system(seed)
    free = np.ones(W.shape[0], dtype=bool)
    free[np.random.default_rng(seed).choice(W.shape[0], 3, replace=False)] = False
    st, Z = null_basis(np.ascontiguousarray(Jc), 6)
    st2, Zf = restricted_null(Z, free)
    assert st == 0 and st2 == 0
    Y = np.ascontiguousarray(W[:, free])
    r = np.random.default_rng(10 + seed).standard_normal(W.shape[0])
    ok, x = lstsq_null(Y, Zf, r, 1e-8)
    assert ok
    ref = np.linalg.pinv(Y, rcond=1e-8) @ r
    np.testing.assert_allclose(x, ref, atol=1e-9 * (1 + np.abs(ref).max()))
    s = np.linalg.svd(Y, compute_uv=False)
    kept = s[s > 1e-8 * s[0]]
    assert not lstsq_null(Y, Zf, r, float(kept[-1] / s[0]))[0]


@pytest.mark.parametrize("seed, m, n_fixed",
                         [(s, m, n) for s in range(3) for m, n in ((6, 1), (6, 3), (12, 2), (12, 3))])
def test_lstsq_fixed_equals_numpy_pinv(seed, m, n_fixed):
    """The posture's least-squares torque of a saturation pass by W_f⁺ and Woodbury
    (``lstsq_fixed``: Y = W's free columns, its rows every joint's) equals numpy's pinv(Y, rcond) r
    on W of random systems, one contact (m 6: W invertible) and two (m 12: null(W) of dimension 6),
    with one to three joints fixed; the QR route (``lstsq_null``) agrees; a cut inside Y's spectrum is
    flagged (ok False), not answered, and so is a call without fixed rows."""
    _, Jc, _, _, W = _random_system(seed, m=m)
    k = W.shape[0]
    fixed = np.sort(np.random.default_rng(seed).choice(k, n_fixed, replace=False))
    free = np.ones(k, dtype=bool)
    free[fixed] = False
    st, Z = null_basis(np.ascontiguousarray(Jc), 6)
    st2, Zf = restricted_null(Z, free)
    Wf = np.ascontiguousarray(W[np.ix_(free, free)])
    st3, Wpf = pinv_null(Wf, Zf, 1e-8)
    assert st == st2 == st3 == 0 and Z.shape[1] == m - 6
    Y = np.ascontiguousarray(W[:, free])
    r = np.random.default_rng(10 + seed).standard_normal(k)
    ok, x = lstsq_fixed(Y, Wpf, Zf, fixed, r, 1e-8)
    assert ok
    ref = np.linalg.pinv(Y, rcond=1e-8) @ r
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-10 * (1 + np.abs(ref).max()))
    ok_qr, x_qr = lstsq_null(Y, Zf, r, 1e-8)
    assert ok_qr
    np.testing.assert_allclose(x, x_qr, rtol=0, atol=1e-10 * (1 + np.abs(ref).max()))
    s = np.linalg.svd(Y, compute_uv=False)
    kept = s[s > 1e-8 * s[0]]
    assert not lstsq_fixed(Y, Wpf, Zf, fixed, r, float(kept[-1] / s[0]))[0]
    assert not lstsq_fixed(Y, Wpf, Zf, fixed[:0], r, 1e-8)[0]
    if Zf.shape[1]:  # a basis that is not null(Y)'s: its columns' singular values are not at round-off
        wrong = np.linalg.qr(np.random.default_rng(seed).standard_normal(Zf.shape))[0]
        assert not lstsq_fixed(Y, Wpf, np.ascontiguousarray(wrong), fixed, r, 1e-8)[0]


def test_lstsq_fixed_declines_a_strongly_coupled_fixed_joint():
    """A fixed joint coupled to a soft direction of W_f (‖C‖_F = ‖B W_f⁺‖_F far above
    WOODBURY_C_MAX): lstsq_fixed declines, and the QR route the caller takes next equals numpy's
    lstsq to 1e-12."""
    rng = np.random.default_rng(2)
    k = 12
    U = np.linalg.qr(rng.standard_normal((k - 1, k - 1)))[0]
    ev = np.exp(rng.uniform(np.log(0.1), 0.0, k - 1))
    ev[0] = 1e-6
    Wf = U @ np.diag(ev) @ U.T
    b = U[:, 0] * np.sqrt(0.9e-6) + 0.01 * U[:, 1:] @ rng.standard_normal(k - 2)
    W = np.block([[Wf, b[:, None]], [b[None, :], np.array([[1.0 + b @ np.linalg.solve(Wf, b)]])]])
    Z = np.zeros((k - 1, 0))
    st, Wp = pinv_null(np.ascontiguousarray(Wf), Z, 1e-12)
    Y = np.ascontiguousarray(W[:, : k - 1])
    r = rng.standard_normal(k)
    assert st == 0 and np.linalg.norm(Y[-1:] @ Wp) > 10 * WOODBURY_C_MAX
    assert not lstsq_fixed(Y, Wp, Z, np.array([k - 1]), r, 1e-12)[0]
    ok, x = lstsq_null(Y, Z, r, 1e-12)
    ref = np.linalg.lstsq(Y, r, rcond=None)[0]
    assert ok
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-12 * (1 + np.abs(ref).max()))


def test_talos_full_takes_the_fast_path_and_equals_the_reference(monkeypatch, record_property):
    """talos_full (nv 50: light gripper and head joints, W's largest eigenvalue ≈ 1.3e5, its smallest
    non-null ≈ 2e-2, the cut rank_tol·λmax ≈ 1.3e-3) is clearly split: the fast path serves it and
    equals the reference path to TOL, or (λmax/λmin ≈ 8e6: the reference's eigh basis is accurate
    to ≈ 2e-9 only) to 10 times the reference's own move at round-off."""
    r = wbc.load_robot("talos_full")
    contacts = _feet(r)
    rng = np.random.default_rng(3)
    fast, ref = AnalyticController(), AnalyticController(fast=False)
    worst = 0.0
    for seed in range(6):
        r.update(r.q_nominal, 0.05 * rng.standard_normal(r.nv))
        tasks = [*_tasks(r, seed), wbc.PostureTask(r)]
        a, b = fast.compute(r, contacts, tasks), ref.compute(r, contacts, tasks)
        assert a.info["path"] == "fast" and b.info["path"] == "reference"
        scale = 1.0 + float(np.max(np.abs(b.tau)))
        diff = float(np.max(np.abs(a.tau - b.tau)))
        here = float(np.max(np.abs(_perturbed_reference(r, contacts, tasks, monkeypatch, seed) - b.tau)))
        assert diff <= max(TOL * scale, 10 * here), (seed, diff, here)
        assert a.status == b.status and a.info["w_rank"] == b.info["w_rank"]
        worst = max(worst, diff / scale)
    _report(record_property, "fast_vs_reference_rel[talos_full]", worst)


@pytest.mark.parametrize("support", ["double", "single"])
def test_kernel_terms_equal_wbc_dynamics(robot, support):
    """contact_terms' Φ, Λc, J̄cᵀ, q̈0 and level_terms' X, F equal wbc.dynamics' (15)-(23) at seeded states."""
    r = robot
    for seed in SEEDS[:4]:
        q, v = _state(r, seed)
        r.update(q, v)
        contacts = _feet(r) if support == "double" else _feet(r, ("left",))
        cd = contact_dynamics(r, contacts)
        Jc, dJc = stack_terms(r, contacts)
        b, g = np.ascontiguousarray(r.b), np.ascontiguousarray(r.g)
        st, Phi, AJ, Lc, JcbarT, mu_c, p_c, qdd0 = contact_terms(np.ascontiguousarray(r.A), b, g,
                                                                 np.ascontiguousarray(Jc), dJc, r.n_base)
        assert st == 0
        for mine, ref in ((Phi, cd.Phi), (Lc, cd.Lambda_c), (JcbarT, cd.JcbarT), (qdd0, cd.qdd_0),
                          (mu_c + p_c, cd.mu_c + cd.p_c)):
            np.testing.assert_allclose(mine, ref, atol=1e-11 * np.abs(ref).max())
        J, dJ, fs = analytic_module._stacked_terms(r, _tasks(r, seed))  # CoM + torso orientation
        td = task_dynamics(cd, r, J, dJ)
        X, F, _, _ = level_terms(Phi, AJ, Lc, dJc, b, g, np.ascontiguousarray(J), dJ, fs, r.n_base)
        np.testing.assert_allclose(X, td.JbarT @ r.S.T, atol=1e-11 * np.abs(X).max())
        Fr = td.Lambda @ fs + td.mu + td.p
        np.testing.assert_allclose(F, Fr, atol=1e-11 * np.abs(Fr).max())


@pytest.mark.parametrize("levels", [1, 2])
@pytest.mark.parametrize("dependent", [False, True])
def test_first_level_by_y_equals_the_weighted_inverse(robot, levels, dependent):
    """Where the contacts fix the base (Jc,b of full column rank: one sole or two), rank W =
    rank Φ and X W⁺ Xᵀ = Λ, so the first level's X# is W⁺ Yᵀ with Y = J Φ Sᵀ (analytic_kernel's
    module docstring): level_terms says so (``clear``), X W⁺ Xᵀ equals numpy's pinv of J Φ Jᵀ, and
    motion_torque with Y0 (one level or two, a posture level below) equals its weighted inverse
    (29) to 1e-10 relative (and a perturbed Y0 moves it: the shortcut is what it computes), also
    where the first level's rows depend on each other (Λ⁻¹ singular: two rows repeated). On a point
    contact (m = 3 < n_base) rank Φ > rank W and X W⁺ Xᵀ ≠ Λ: first_solve does not take the
    shortcut, and the fast path equals the reference path there."""
    r = robot
    nb = r.n_base
    for seed in SEEDS[:3]:
        q, v = _state(r, seed)
        r.update(q, v)
        for support in ("single", "double", "point"):
            contacts = {"single": _feet(r, ("left",)), "double": _feet(r),
                        "point": [wbc.PointContact(r.foot("left"))]}[support]
            for c in contacts:
                c.anchor(r)
            Jc, dJc = stack_terms(r, contacts)
            A, b, g = np.ascontiguousarray(r.A), np.ascontiguousarray(r.b), np.ascontiguousarray(r.g)
            Jc = np.ascontiguousarray(Jc)
            m = Jc.shape[0]
            _, Phi, AJ, Lc, JcbarT, mu_c, p_c, qdd0 = contact_terms(A, b, g, Jc, dJc, nb)
            J, dJ, fs = analytic_module._stacked_terms(r, _tasks(r, seed, swing="right"))
            if dependent:  # two rows repeated at the top: the first level's own rows depend on each other
                J, dJ, fs = np.vstack([J[:2], J]), np.r_[dJ[:2], dJ], np.r_[fs[:2], fs]
            cut = 4 if levels == 2 else J.shape[0]
            X0, F0, Y0, clear = level_terms(Phi, AJ, Lc, dJc, b, g, np.ascontiguousarray(J[:cut]), dJ[:cut],
                                            fs[:cut], nb, 1e-6)
            W = np.ascontiguousarray(Phi[nb:, nb:])
            st, Wp, Z = w_pinv(W, Jc, nb, 1e-8)
            assert st == 0
            Lam = np.linalg.pinv(J[:cut] @ Phi @ J[:cut].T, rcond=1e-8, hermitian=True)
            XWX = X0 @ Wp @ X0.T
            if support == "point":
                assert Z.shape[1] != m - nb and np.abs(XWX - Lam).max() > 1e-3 * np.abs(Lam).max()
                # first_solve does not take the shortcut here: the fast path still equals the reference
                tasks = [*_tasks(r, seed, swing="right"), wbc.PostureTask(r)]
                fast = AnalyticController().compute(r, contacts, tasks)
                ref = AnalyticController(fast=False).compute(r, contacts, tasks)
                assert fast.info["path"] == "fast"
                np.testing.assert_allclose(fast.tau, ref.tau, rtol=0, atol=TOL * (1 + np.abs(ref.tau).max()))
                continue
            assert clear and Z.shape[1] == m - nb
            np.testing.assert_allclose(XWX, Lam, atol=1e-9 * np.abs(Lam).max())
            X, F, lev = X0, F0, np.array([0, cut])
            if levels == 2:
                X1, F1, _, _ = level_terms(Phi, AJ, Lc, dJc, b, g, np.ascontiguousarray(J[cut:]), dJ[cut:], fs[cut:],
                                           nb)
                X, F, lev = np.vstack([X0, X1]), np.r_[F0, F1], np.array([0, cut, J.shape[0]])
            Jp = np.ascontiguousarray(r.S)  # a posture level on every actuated joint
            fsp = np.random.default_rng(seed).standard_normal(r.na)
            none = np.zeros((0, m))
            args = (Wp, Z, np.ascontiguousarray(X), F, lev, np.ascontiguousarray(Phi[:, nb:]), qdd0, Jp,
                    np.zeros(r.na), fsp, np.array([[0, r.na, 1]]), -np.ascontiguousarray(JcbarT[:, nb:]),
                    mu_c + p_c, none, np.zeros(0), none, 1e-6, 1e-8, 1e-8)
            ref = motion_torque(*args)
            scale = 1 + np.abs(ref).max()
            np.testing.assert_allclose(motion_torque(*args, Y0), ref, rtol=0, atol=1e-10 * scale)
            assert np.abs(motion_torque(*args, 1.001 * Y0) - ref).max() > 1e-6 * scale  # Y0 is what it reads


def _perturbed_reference(r, contacts, tasks, monkeypatch, seed: int) -> np.ndarray:
    """The reference path with W (27) perturbed at round-off (a symmetric 1e-16 · max|W| · N(0, 1)):
    the same math, other round-off (the reference's own floor at this state)."""
    build = AnalyticController._reference_terms
    rng = np.random.default_rng(seed)

    def perturbed(robot, contacts, levels, rows):
        terms, floor = build(robot, contacts, levels, rows)
        E = rng.standard_normal(terms.W.shape)
        W = terms.W + 1e-16 * np.abs(terms.W).max() * 0.5 * (E + E.T)
        return dataclasses.replace(terms, W=W), floor

    with monkeypatch.context() as mp:
        mp.setattr(AnalyticController, "_reference_terms", staticmethod(perturbed))
        return AnalyticController(fast=False).compute(r, contacts, tasks).tau


@pytest.mark.parametrize("support", ["double", "single"])
@pytest.mark.parametrize("limits", ["real", "binding"])
def test_fast_path_equals_the_reference(robot, support, limits, monkeypatch, record_property):
    """Seeded states with CoM + torso (+ swing foot) + posture, at the robot's real limits (clamped
    and saturated steps among them, counted) and with three joints bound at 60 % of their unlimited
    torque: the fast path's torques equal the reference's to TOL · (1 + max|τ|), its statuses and
    info the same, ``info["path"] == "fast"``."""
    r = robot
    real = r.tau_max.copy()
    worst, floor, clamped, saturated, beyond = 0.0, 0.0, 0, 0, 0
    try:
        for seed in SEEDS:
            q, v = _state(r, seed)
            r.update(q, v)
            contacts = _feet(r) if support == "double" else _feet(r, ("left",))
            tasks = _tasks(r, seed) if support == "double" else _tasks(r, seed, swing="right")
            tasks.append(wbc.PostureTask(r))
            if limits == "binding":
                r.tau_max = np.full(r.na, np.inf)
                free = AnalyticController(fast=False).compute(r, contacts, tasks).tau
                r.tau_max = _limits(r, free, 3, 0.6)
                r.update(q, v)
            fast = AnalyticController().compute(r, contacts, tasks)
            ref = AnalyticController(fast=False).compute(r, contacts, tasks)
            assert fast.info["path"] == "fast" and ref.info["path"] == "reference"
            scale = 1.0 + float(np.max(np.abs(ref.tau)))
            diff = float(np.max(np.abs(fast.tau - ref.tau)))
            worst = max(worst, diff / scale)
            here = float(np.max(np.abs(_perturbed_reference(r, contacts, tasks, monkeypatch, seed) - ref.tau)))
            floor = max(floor, here / scale)
            # TOL, or where the reference itself moves more than TOL at round-off (a clamp on a
            # near-singular W + regularisation, then many joints saturated), 10 times its own move
            assert diff <= max(TOL * scale, 10 * here), (seed, diff, here)
            beyond += diff > TOL * scale
            assert fast.status == ref.status
            for key in ("saturated", "saturation_kept", "clamped_rows", "w_rank"):
                assert fast.info.get(key) == ref.info.get(key), key
            np.testing.assert_allclose(fast.qdd, ref.qdd, atol=1e-8 * (1 + np.abs(ref.qdd).max()))
            clamped += bool(ref.info.get("clamped_rows"))
            saturated += bool(ref.info["saturated"])
            r.tau_max = real.copy()
    finally:
        r.tau_max = real
    _report(record_property, f"fast_vs_reference_rel[{r.name},{support},{limits}]", worst)
    _report(record_property, f"reference_perturbed_rel[{r.name},{support},{limits}]", floor)
    _report(record_property, f"states_beyond_TOL[{r.name},{support},{limits}]", beyond)
    assert clamped >= 1 and saturated >= 1  # the seeded states include clamped and saturated steps


def test_plain_controller_takes_the_fast_path_too(robot):
    r = robot
    q, v = _state(r, 0)
    r.update(q, v)
    contacts, tasks = _feet(r), _tasks(r, 0)
    fast = PlainAnalyticController().compute(r, contacts, tasks)
    ref = PlainAnalyticController(fast=False).compute(r, contacts, tasks)
    assert fast.info["path"] == "fast"
    assert np.max(np.abs(fast.tau - ref.tau)) <= TOL * (1 + np.abs(ref.tau).max())


def test_fallback_is_visible_and_equals_the_reference(robot):
    """Cases the kernel leaves to the reference: a redundant contact (the same sole twice: Λc⁻¹
    singular) and a rank_tol inside W's kept spectrum. ``info["path"]`` says so, the torque is the
    reference's."""
    r = robot
    q, v = _state(r, 1)
    r.update(q, v)
    lx, ly = r.sole_size
    twice = _feet(r) + [wbc.PlaneContact(r.foot("left"), lx, ly)]
    cases = [(twice, {}, STATUS[2]), (_feet(r), {"rank_tol": 1e-3}, STATUS[4])]
    for contacts, kw, reason in cases:
        tasks = _tasks(r, 1)
        cmd = AnalyticController(**kw).compute(r, contacts, tasks)
        ref = AnalyticController(fast=False, **kw).compute(r, contacts, tasks)
        assert cmd.info["path"] == "reference"
        assert cmd.info["fast_fallback"] == reason
        np.testing.assert_array_equal(cmd.tau, ref.tau)


@pytest.mark.parametrize("kind", ["base_height", "hands_midpoint"])
@pytest.mark.parametrize("stacking", ["own level", "with the CoM"])
def test_a_users_python_task_joins_the_compiled_terms(kind, stacking, monkeypatch):
    """A user's task (no compiled declaration: its Python ``terms`` join the compiled rows) beside
    the built-in ones: the fast path (``info["path"] == "fast"``) equals the reference path, which
    takes every task's Python terms, to TOL or (the base height stacked with the CoM: a nearly
    singular level, saturated joints) to 10 times the reference's own move at round-off."""
    from test_custom_task import _make

    r = wbc.load_robot("talos")
    contacts = _feet(r)
    for seed in range(4):
        q, v = _state(r, seed)
        r.update(q, v)
        user = _make(kind, r)
        user.priority = 0 if stacking == "with the CoM" else 1
        tasks = [*_tasks(r, seed), user, wbc.PostureTask(r)]
        a = AnalyticController().compute(r, contacts, tasks)
        b = AnalyticController(fast=False).compute(r, contacts, tasks)
        assert a.info["path"] == "fast"
        diff = float(np.max(np.abs(a.tau - b.tau)))
        here = float(np.max(np.abs(_perturbed_reference(r, contacts, tasks, monkeypatch, seed) - b.tau)))
        assert diff <= max(TOL * (1 + np.max(np.abs(b.tau))), 10 * here), (seed, diff, here)
        assert a.status == b.status


# --------------------------------------------------------------------------- step 6: release
RELEASE_CASES = [("talos", 5), ("g1", 0)]  # double support, three joints bound at 60 %


@pytest.mark.parametrize("name, seed", RELEASE_CASES)
def test_release_lowers_the_task_error(name, seed, record_property):
    """A seeded double-support state with three joints' limits at 60 % of their unlimited torque:
    with release a fixed joint is freed, no limit is exceeded, the contact conditions hold, the task
    error reported is the one pinocchio's contact dynamics gives, and it is lower than without release."""
    r = wbc.load_robot(name)
    q, v = _state(r, seed)
    r.update(q, v)
    contacts, tasks = _feet(r), _tasks(r, seed)
    r.tau_max = np.full(r.na, np.inf)
    free = AnalyticController().compute(r, contacts, tasks).tau
    r.tau_max = _limits(r, free, 3, 0.6)
    r.update(q, v)
    cmd = AnalyticController().compute(r, contacts, tasks)
    stuck = AnalyticController(saturation_release=False).compute(r, contacts, tasks)
    viol, err = _errors(r, contacts, tasks, q, v, cmd.tau)
    viol0, err0 = _errors(r, contacts, tasks, q, v, stuck.tau)
    _report(record_property, f"task_error_release,without[{name},{seed}]", (err, err0))
    assert cmd.info["saturation_released"] >= 1
    assert stuck.info.get("saturation_released", 0) == 0
    assert np.all(np.abs(cmd.tau) <= r.tau_max)
    assert viol <= 1e-6
    assert err == pytest.approx(cmd.info["task_acc_error"], abs=1e-7)
    assert err <= err0 and err0 > 1.0 > 1e3 * err  # measured: ~1e-11 against 4-12 m/s²


def test_release_leaves_unsaturated_steps_bit_identical(robot):
    """No joint over its limit: the same torque, bit for bit, with and without release."""
    r = robot
    for seed in SEEDS[:3]:
        q, v = _state(r, seed)
        r.update(q, v)
        contacts, tasks = _feet(r), _tasks(r, seed)
        real = r.tau_max.copy()
        try:
            r.tau_max = np.full(r.na, np.inf)
            a = AnalyticController().compute(r, contacts, tasks)
            b = AnalyticController(saturation_release=False).compute(r, contacts, tasks)
        finally:
            r.tau_max = real
        assert a.info["saturated"] == 0
        np.testing.assert_array_equal(a.tau, b.tau)


def test_every_joint_at_its_limit_is_a_command_not_an_exception(robot):
    """Limits so low that step 6 fixes every joint (the saturation passes' W_f is empty): a finite
    command within the limits, the same on both paths."""
    r = robot
    real = r.tau_max.copy()
    q, v = _state(r, 0)
    r.update(q, v)
    contacts, tasks = _feet(r), _tasks(r, 0)
    try:
        r.tau_max = np.full(r.na, 1e-3)
        fast = AnalyticController().compute(r, contacts, tasks)
        ref = AnalyticController(fast=False).compute(r, contacts, tasks)
    finally:
        r.tau_max = real
    assert fast.status != "failed" and np.all(np.isfinite(fast.tau))
    assert np.all(np.abs(fast.tau) <= 1e-3)
    assert fast.info["saturated"] == r.na
    np.testing.assert_allclose(fast.tau, ref.tau, atol=1e-12)


def _same_command(a, b) -> None:
    """Two commands equal bit for bit: τ, q̈, wrenches, status and info (not the timings)."""
    np.testing.assert_array_equal(a.tau, b.tau)
    np.testing.assert_array_equal(a.qdd, b.qdd)
    assert len(a.wrenches) == len(b.wrenches)
    for wa, wb in zip(a.wrenches, b.wrenches, strict=True):
        np.testing.assert_array_equal(wa, wb)
    assert a.status == b.status
    assert a.info == b.info


def test_kept_state_equals_a_fresh_controller_as_the_task_set_changes(robot):
    """One controller steps a scene that changes (a task's priority, a task switched off and on, a
    task and a contact-force task added, a contact removed, a contact's friction and ramp): at each
    change and at the two steps after it (the same objects again: the kept levels and terms table),
    its command equals a fresh controller's at the same state, bit for bit. A kept table or level
    set that outlived a change would give the old task set's torque (a52d96d reused the table of
    the same tasks in the same order with its old level boundaries after a priority change:
    3.5e-11 N·m here, 7e-10 after the task was switched back on)."""
    r = robot
    contacts = _feet(r)
    tasks = [*_tasks(r, 0), wbc.PostureTask(r)]
    foot = wbc.FrameTask(r.foot("right"), "position")
    foot.set_reference(r.placement(r.foot("right")).translation)
    changes = [
        ("none", lambda: None),
        ("priority", lambda: setattr(tasks[1], "priority", 1)),  # the torso in its own level
        ("switched off", lambda: setattr(tasks[0], "active", False)),
        ("switched on", lambda: setattr(tasks[0], "active", True)),
        ("force task", lambda: tasks.append(wbc.ContactForceTask(contacts[1], [0, 0, 200.0, 0, 0, 0], components=[2]))),
        ("friction", lambda: setattr(contacts[0], "mu", 0.3)),  # a contact changed, the tasks kept
        ("ramp", lambda: setattr(contacts[1], "ramp", 0.5)),
        ("contact removed", lambda: contacts.pop()),
        ("task added", lambda: tasks.append(foot)),
    ]
    ctrl = AnalyticController()
    kept = []
    for i, (_, change) in enumerate(changes):
        change()
        for k in range(3):  # the step at the change, then the same objects again
            q, v = _state(r, 3 * i + k)
            r.update(q, v)
            cmd = ctrl.compute(r, contacts, tasks)
            kept.append(ctrl._split_kept)
            assert cmd.info["path"] == "fast"
            _same_command(cmd, AnalyticController().compute(r, contacts, tasks))
    # the last step of every change kept the split (and with it the levels and the table); a
    # contact's change keeps the tasks' split: the table follows the contact's revision
    assert kept[2::3] == [True] * len(changes)
    assert kept[3::3] == [False, False, False, False, True, True, False, False]  # mu, ramp: kept


def test_force_tasks_that_fix_every_internal_force_equal_the_reference(robot):
    """Contact-force tasks on every component of both soles (12 rows on the 6 internal forces of
    double support: Cf G Z tall, of full column rank, so motion_torque solves it by one QR and
    skips the V.A rows, which the force tasks leave no freedom), with a posture task: the fast
    path's torques equal the reference's (which forms M⁺ and N = I − M⁺M by SVD) to TOL, and
    the targets' internal part is met (the contact wrenches' residual is the targets' external
    part, not a round-off choice)."""
    r = robot
    for seed in (2, 3, 4):  # task sets that leave these targets unclamped at rest (checked below)
        rng = np.random.default_rng(seed)
        r.update(r.q_nominal, np.zeros(r.nv))
        contacts = _feet(r)
        tasks = [*_tasks(r, seed), wbc.PostureTask(r)]
        # targets near the controller's own choice, inside the contact conditions (no clamp: the
        # torque is motion_torque's)
        own = AnalyticController(fast=False).compute(r, contacts, tasks).wrenches
        tasks += [wbc.ContactForceTask(c, w + rng.normal(0, [1, 1, 5, 0.1, 0.1, 0.1]))
                  for c, w in zip(contacts, own, strict=True)]
        fast = AnalyticController().compute(r, contacts, tasks)
        ref = AnalyticController(fast=False).compute(r, contacts, tasks)
        assert fast.info["path"] == "fast" and not ref.info.get("clamped_rows") and not ref.info["saturated"]
        assert np.max(np.abs(fast.tau - ref.tau)) <= TOL * (1 + np.abs(ref.tau).max()), seed
        for w_fast, w_ref in zip(fast.wrenches, ref.wrenches, strict=True):
            np.testing.assert_allclose(w_fast, w_ref, atol=1e-7 * (1 + np.abs(w_ref).max()))
