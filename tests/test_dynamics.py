"""Contact-consistent dynamics (4)-(18) against independent references.

References: pinocchio's KKT contact dynamics (``pin.forwardDynamics`` with the same Jc and
drift), pinocchio's ``constraintDynamics`` with its own RigidConstraintModels (its own
Jacobians and drifts), the centroidal Newton-Euler equations, and plain dense linear algebra.
Sign: f is the environment's wrench on the robot, A q̈ + b + g = Sᵀτ + Jcᵀ f.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.contacts import stack_terms
from wbc.errors import ConfigError, WbcError

CASES = ("two_planes", "one_plane", "line", "plane_and_hand_point")
N_RANDOM = 20
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


def _wrench_world_at(robot, contact, f, point) -> np.ndarray:
    """(6,) wrench f of a contact as [force; moment about ``point``] in world axes."""
    w = contact.wrench6(f)
    oMc = robot.placement(contact.frame)
    R, p = oMc.rotation, oMc.translation
    force, moment = R @ w[:3], R @ w[3:]
    return np.concatenate([force, moment + np.cross(p - point, force)])


# --------------------------------------------------------------------------- (9)-(10) vs pinocchio
@pytest.mark.parametrize("case", CASES)
def test_constrained_dynamics_matches_pinocchio_kkt(robot, random_state, contact_sets, rel_err, case):
    """(9)-(10) agree with pinocchio's KKT solve [A Jcᵀ; Jc 0] [q̈; -f] = [Sᵀτ - b - g; -J̇c v]
    (qdd and data.lambda_c) to 1e-8 relative, for N_RANDOM random (q, v, τ)."""
    contacts = contact_sets(robot)[case]
    data = robot.model.createData()
    worst_qdd = worst_f = 0.0
    for seed in range(N_RANDOM):
        q, v, tau = random_state(robot, seed)
        qdd, wrenches = wbc.constrained_dynamics(robot, contacts, q, v, tau)
        assert [w.shape for w in wrenches] == [(c.dim,) for c in contacts]
        Jc, drift = stack_terms(robot, contacts)
        a = pin.forwardDynamics(robot.model, data, q, v, robot.S.T @ tau, Jc, drift, 0.0)
        worst_qdd = max(worst_qdd, rel_err(qdd, a))
        worst_f = max(worst_f, rel_err(np.concatenate(wrenches), data.lambda_c))
    assert worst_qdd < 1e-8 and worst_f < 1e-8, (worst_qdd, worst_f)


def _rigid_constraints(robot, spec):
    m = robot.model
    models = pin.StdVec_RigidConstraintModel()
    for frame, kind in spec:
        fr = m.frames[robot.frame_id(frame)]
        ct = pin.ContactType.CONTACT_6D if kind == "6d" else pin.ContactType.CONTACT_3D
        models.append(pin.RigidConstraintModel(ct, m, fr.parentJoint, fr.placement, pin.ReferenceFrame.LOCAL))
    datas = pin.StdVec_RigidConstraintData()
    for cm in models:
        datas.append(cm.createData())
    return models, datas


def _pin_constraint_dynamics(robot, spec, q, v, tau):
    m = robot.model
    d = m.createData()
    models, datas = _rigid_constraints(robot, spec)
    try:
        pin.initConstraintDynamics(m, d, models, datas)  # pinocchio 4
    except TypeError:  # pinocchio 3 (Boost.Python's ArgumentError is a TypeError)
        pin.initConstraintDynamics(m, d, models)
    prox = pin.ProximalSettings(1e-14, 0.0, 1)  # no proximal regularisation: the exact KKT solution
    a = pin.constraintDynamics(m, d, q, v, robot.S.T @ tau, models, datas, prox)
    return a.copy(), d.lambda_c.copy()


@pytest.mark.parametrize("case", ["two_planes", "plane_and_hand_point"])
def test_constrained_dynamics_matches_pinocchio_constraint_dynamics_at_rest(
    robot, random_state, contact_sets, rel_err, case
):
    """Independent of wbc's Jacobians and drifts: pin.constraintDynamics with CONTACT_6D (LOCAL)
    for a plane and CONTACT_3D (LOCAL) for a point, at v = 0 (where classical and spatial
    drifts coincide, both zero): same q̈ and forces."""
    contacts = contact_sets(robot)[case]
    spec = [(c.frame, "6d" if c.kind == "plane" else "3d") for c in contacts]
    worst = 0.0
    for seed in range(10):
        q, _, tau = random_state(robot, seed)
        v = np.zeros(robot.nv)
        qdd, wrenches = wbc.constrained_dynamics(robot, contacts, q, v, tau)
        a, lam = _pin_constraint_dynamics(robot, spec, q, v, tau)
        worst = max(worst, rel_err(qdd, a), rel_err(np.concatenate(wrenches), lam))
    assert worst < 1e-8


def test_point_contact_matches_constraint_dynamics_in_motion(robot, random_state, rel_err):
    """For a point contact pinocchio's CONTACT_3D drift is the classical acceleration, as wbc's:
    they agree at random non-zero v too. (A 6D contact's drift in pinocchio is the spatial
    acceleration, which differs from the classical by [ω × v; 0]: the two agree only where the
    contact frame does not move, i.e. where the rigid-contact assumption holds.)"""
    contacts = [wbc.PointContact(robot.hand("right"))]
    worst = 0.0
    for seed in range(10):
        q, v, tau = random_state(robot, seed)
        qdd, wrenches = wbc.constrained_dynamics(robot, contacts, q, v, tau)
        a, lam = _pin_constraint_dynamics(robot, [(robot.hand("right"), "3d")], q, v, tau)
        worst = max(worst, rel_err(qdd, a), rel_err(wrenches[0], lam))
    assert worst < 1e-8


@pytest.mark.parametrize("case", CASES)
def test_constrained_dynamics_satisfies_its_equations(robot, random_state, contact_sets, case):
    """Residuals: A q̈ + b + g = Sᵀτ + Jcᵀ f, Jc q̈ + J̇c v = 0, and (10) with hc (12)."""
    contacts = contact_sets(robot)[case]
    for seed in range(5):
        q, v, tau = random_state(robot, seed)
        qdd, wrenches = wbc.constrained_dynamics(robot, contacts, q, v, tau)
        f = np.concatenate(wrenches)
        Jc, drift = stack_terms(robot, contacts)
        Gamma = robot.S.T @ tau
        lhs = robot.A @ qdd + robot.b + robot.g
        scale = np.abs(lhs).max() + np.abs(Gamma).max()
        assert np.abs(lhs - Gamma - Jc.T @ f).max() < 1e-9 * scale
        assert np.abs(Jc @ qdd + drift).max() < 1e-9 * (np.abs(Jc @ qdd).max() + 1)
        cd = wbc.contact_dynamics(robot, contacts)
        np.testing.assert_allclose(cd.h_c, -Jc.T @ (cd.mu_c + cd.p_c))
        assert np.abs(lhs + cd.h_c - (np.eye(robot.nv) - cd.Pc) @ Gamma).max() < 1e-9 * scale


def test_contact_wrenches_obey_newton_euler(robot, random_state, contact_sets):
    """Centroidal momentum: ḣ_G = Σ contact wrenches about the CoM (world axes) + m g. This checks
    the wrench sign (environment on robot), the contact frame axes and the moment components."""
    contacts = contact_sets(robot)["two_planes"] + [wbc.PointContact(robot.hand("left"))]
    m, d = robot.model, robot.model.createData()
    gravity = m.gravity.linear
    for seed in range(5):
        q, v, tau = random_state(robot, seed)
        qdd, wrenches = wbc.constrained_dynamics(robot, contacts, q, v, tau)
        dhg = pin.computeCentroidalMomentumTimeVariation(m, d, q, v, qdd)
        c = robot.com
        total = sum(_wrench_world_at(robot, ct, f, c) for ct, f in zip(contacts, wrenches, strict=True))
        total[:3] += robot.mass * gravity
        ref = np.concatenate([dhg.linear, dhg.angular])
        np.testing.assert_allclose(total, ref, rtol=0, atol=1e-8 * np.abs(ref).max())
        # and the CoM acceleration from q̈: m c̈ = Σ f + m g
        np.testing.assert_allclose(
            robot.mass * (robot.Jcom @ qdd + robot.com_drift), ref[:3], atol=1e-8 * np.abs(ref).max()
        )


def test_standing_still_carries_the_weight(robot):
    """Closed form: at the nominal posture at rest, with τ that holds every joint (q̈ = 0), the two
    soles carry m g in total and no net horizontal force."""
    lx, ly = robot.sole_size
    contacts = [wbc.PlaneContact(robot.foot(s), lx, ly) for s in ("left", "right")]
    robot.update(robot.q_nominal, np.zeros(robot.nv))
    Jc, _ = stack_terms(robot, contacts)
    # q̈ = 0: [Sᵀ Jcᵀ] [τ; f] = g, least-norm solution
    sol = np.linalg.lstsq(np.hstack([robot.S.T, Jc.T]), robot.g, rcond=None)[0]
    tau = sol[: robot.na]
    qdd, wrenches = wbc.constrained_dynamics(robot, contacts, robot.q_nominal, np.zeros(robot.nv), tau)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-8)
    weight = robot.mass * 9.81
    total = sum(_wrench_world_at(robot, c, f, robot.com) for c, f in zip(contacts, wrenches, strict=True))
    assert robot.model.gravity.linear == pytest.approx([0, 0, -9.81])
    np.testing.assert_allclose(total, [0, 0, weight, 0, 0, 0], rtol=0, atol=1e-9 * weight)
    for f in wrenches:
        assert f[2] > 0.1 * weight  # both soles push


# --------------------------------------------------------------------------- contact space terms
@pytest.mark.parametrize("case", CASES)
def test_contact_space_terms_against_dense_algebra(robot, random_state, contact_sets, case):
    """Λc, J̄cᵀ, μc, pc, Pc, Φ (5)-(8), (11) equal their definitions with explicit inverses;
    Λc is symmetric positive definite."""
    contacts = contact_sets(robot)[case]
    for seed in range(5):
        q, v, _ = random_state(robot, seed)
        robot.update(q, v)
        cd = wbc.contact_dynamics(robot, contacts)
        Jc, dJc = stack_terms(robot, contacts)
        Ainv = np.linalg.inv(robot.A)
        Lc = np.linalg.inv(Jc @ Ainv @ Jc.T)
        JcbarT = Lc @ Jc @ Ainv
        assert cd.m == Jc.shape[0] == sum(c.dim for c in contacts)
        np.testing.assert_allclose(cd.Lambda_c, Lc, rtol=1e-8, atol=1e-8 * np.abs(Lc).max())
        np.testing.assert_allclose(cd.JcbarT, JcbarT, atol=1e-8 * np.abs(JcbarT).max())
        np.testing.assert_allclose(cd.mu_c, Lc @ (Jc @ Ainv @ robot.b - dJc), atol=1e-7 * (1 + np.abs(cd.mu_c).max()))
        np.testing.assert_allclose(cd.p_c, Lc @ Jc @ Ainv @ robot.g, atol=1e-7 * (1 + np.abs(cd.p_c).max()))
        np.testing.assert_allclose(cd.Pc, Jc.T @ JcbarT, atol=1e-8)
        np.testing.assert_allclose(cd.Phi, Ainv @ (np.eye(robot.nv) - Jc.T @ JcbarT), atol=1e-8 * np.abs(Ainv).max())
        np.testing.assert_allclose(cd.Lambda_c, cd.Lambda_c.T, rtol=0, atol=1e-10 * np.abs(Lc).max())
        assert np.linalg.eigvalsh(cd.Lambda_c).min() > 0


@pytest.mark.parametrize("case", CASES)
def test_projection_identities(robot, random_state, contact_sets, case):
    """Pc = Jcᵀ J̄cᵀ is the (A⁻¹-weighted) projector onto the contact forces' range:
    Pc² = Pc, Pc Jcᵀ = Jcᵀ, J̄cᵀ Jcᵀ = I (J̄c is a generalised inverse of Jc), Pc A symmetric;
    Φ = A⁻¹(I − Pc) is symmetric PSD of rank n − m with Jc Φ = 0 and Φ A Φ = Φ.
    Hence the split Γ = Pc Γ + (I − Pc) Γ: Pc Γ only loads the contacts (Φ Pc = 0, no
    acceleration), (I − Pc) Γ only moves the robot (J̄cᵀ (I − Pc) = 0, no contact force)."""
    contacts = contact_sets(robot)[case]
    n = robot.nv
    In = np.eye(n)
    rng = np.random.default_rng(5)
    for seed in range(3):
        q, v, tau = random_state(robot, seed)
        robot.update(q, v)
        cd = wbc.contact_dynamics(robot, contacts)
        Jc, Pc, Phi, m = cd.Jc, cd.Pc, cd.Phi, cd.m
        sA = np.abs(robot.A).max()
        sPhi = np.abs(Phi).max()
        np.testing.assert_allclose(Pc @ Pc, Pc, atol=1e-9)
        np.testing.assert_allclose(Pc @ Jc.T, Jc.T, atol=1e-9)
        np.testing.assert_allclose((In - Pc) @ Jc.T, 0, atol=1e-9)
        np.testing.assert_allclose(cd.JcbarT @ Jc.T, np.eye(m), atol=1e-9)
        PA = Pc @ robot.A
        np.testing.assert_allclose(PA, PA.T, atol=1e-9 * sA)
        np.testing.assert_allclose(Phi, Phi.T, atol=0)
        ev = np.linalg.eigvalsh(Phi)
        assert ev.min() > -1e-10 * ev.max()
        assert np.linalg.matrix_rank(Phi, tol=1e-10 * ev.max()) == n - m
        np.testing.assert_allclose(Jc @ Phi, 0, atol=1e-9 * sPhi)
        np.testing.assert_allclose(Phi @ robot.A @ Phi, Phi, atol=1e-9 * sPhi)
        np.testing.assert_allclose(Phi @ Pc, 0, atol=1e-9 * sPhi)
        np.testing.assert_allclose(cd.JcbarT @ (In - Pc), 0, atol=1e-9 * np.abs(cd.JcbarT).max())
        # behaviourally: through (9) and (10)
        Gamma = robot.S.T @ tau + rng.standard_normal(n)
        f0 = cd.wrenches(np.zeros(n))
        np.testing.assert_allclose(cd.wrenches((In - Pc) @ Gamma), f0, atol=1e-8 * (1 + np.abs(f0).max()))
        np.testing.assert_allclose(cd.qdd(Pc @ Gamma), cd.qdd_0, atol=1e-8 * (1 + np.abs(cd.qdd_0).max()))


@pytest.mark.parametrize("case", CASES)
def test_actuated_acceleration_energy_matrix_rank(robot, random_state, contact_sets, case):
    """W = S Φ Sᵀ (27) loses one rank per constraint beyond the six the base needs: rank
    na − max(0, m − 6) (Talos in double support: 26 of 32, the internal-force redundancy)."""
    contacts = contact_sets(robot)[case]
    q, v, _ = random_state(robot, 0)
    robot.update(q, v)
    cd = wbc.contact_dynamics(robot, contacts)
    W = robot.S @ cd.Phi @ robot.S.T
    ev = np.linalg.eigvalsh(W)
    rank = int(np.sum(ev > 1e-10 * ev.max()))
    assert rank == robot.na - max(0, cd.m - 6)
    if robot.name == "talos" and case == "two_planes":
        assert (rank, robot.na) == (26, 32)


def test_no_contact_is_free_floating_dynamics(robot, random_state):
    q, v, tau = random_state(robot, 0)
    qdd, wrenches = wbc.constrained_dynamics(robot, [], q, v, tau)
    assert wrenches == []
    ref = pin.aba(robot.model, robot.model.createData(), q, v, robot.S.T @ tau)
    np.testing.assert_allclose(qdd, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


# --------------------------------------------------------------------------- task space (14)-(18)
def _tasks(robot):
    com = wbc.ComTask()
    hand = wbc.FrameTask(robot.hand("right"), "pose")
    return {"com": com, "hand_pose": hand}


@pytest.mark.parametrize("case", ["two_planes", "one_plane"])
@pytest.mark.parametrize("task_name", ["com", "hand_pose"])
def test_task_acceleration_from_14_equals_jacobian_of_10(robot, random_state, contact_sets, rel_err, case, task_name):
    """ẍ = Λ⁻¹ (J̄ᵀ Γ − μ − p) from (14)-(18) equals J q̈ + J̇ v with q̈ from (10), for random τ;
    Λ is symmetric positive definite, J̄ᵀ = Λ J Φ."""
    contacts = contact_sets(robot)[case]
    task = _tasks(robot)[task_name]
    worst = 0.0
    for seed in range(10):
        q, v, tau = random_state(robot, seed)
        qdd, _ = wbc.constrained_dynamics(robot, contacts, q, v, tau)
        cd = wbc.contact_dynamics(robot, contacts)
        J, dJ = task.jacobian(robot), task.drift(robot)
        td = wbc.task_dynamics(cd, robot, J, dJ)
        Gamma = robot.S.T @ tau
        xdd_14 = np.linalg.solve(td.Lambda, td.JbarT @ Gamma - td.mu - td.p)
        xdd_10 = J @ qdd + dJ
        worst = max(worst, rel_err(xdd_14, xdd_10))
        # Λ ẍ + μ + p = F = J̄ᵀ Γ
        F = td.JbarT @ Gamma
        assert rel_err(td.Lambda @ xdd_10 + td.mu + td.p, F) < 1e-8
        np.testing.assert_allclose(td.Lambda, td.Lambda.T, rtol=0, atol=1e-10 * np.abs(td.Lambda).max())
        assert np.linalg.eigvalsh(td.Lambda).min() > 0
        Lam = np.linalg.inv(J @ cd.Phi @ J.T)
        np.testing.assert_allclose(td.Lambda, Lam, rtol=1e-7, atol=1e-9 * np.abs(Lam).max())
        np.testing.assert_allclose(td.JbarT, Lam @ J @ cd.Phi, atol=1e-7 * np.abs(td.JbarT).max())
    assert worst < 1e-8, worst


def test_task_blocked_by_the_contacts_gets_the_pseudo_inverse(robot, random_state, contact_sets):
    """A task the contacts block has J Φ Jᵀ = 0 up to rounding: Λ is its pseudo-inverse, not the
    inverse of rounding noise. Wholly blocked (the pose of a sole in plane contact): Λ = 0, so
    J̄ᵀ, μ, p = 0 and the task asks for no force. Partly blocked (CoM stacked with the position of
    a sole in contact): Λ stays of the order of the CoM's, is a pseudo-inverse of J Φ Jᵀ, and
    (14) still gives the free rows' acceleration, the blocked rows' being 0."""
    contacts = contact_sets(robot)["two_planes"]
    sole = wbc.FrameTask(robot.foot("left"), "pose")
    stacked = [wbc.ComTask(), wbc.FrameTask(robot.foot("left"), "position")]
    for seed in range(5):
        q, v, tau = random_state(robot, seed)
        qdd, _ = wbc.constrained_dynamics(robot, contacts, q, v, tau)
        cd = wbc.contact_dynamics(robot, contacts)
        td = wbc.task_dynamics(cd, robot, sole.jacobian(robot), sole.drift(robot))
        assert np.abs(td.Lambda).max() < 1e-6
        assert np.abs(td.JbarT).max() < 1e-6 and np.abs(td.mu).max() < 1e-6 and np.abs(td.p).max() < 1e-6
        J = np.vstack([t.jacobian(robot) for t in stacked])
        dJ = np.concatenate([t.drift(robot) for t in stacked])
        td = wbc.task_dynamics(cd, robot, J, dJ)
        M = J @ cd.Phi @ J.T
        assert np.abs(td.Lambda).max() < 1e3 * robot.mass
        np.testing.assert_allclose(M @ td.Lambda @ M, M, atol=1e-9 * np.abs(M).max())
        xdd = J @ qdd + dJ
        np.testing.assert_allclose(xdd[3:], 0.0, atol=1e-8 * (1 + np.abs(xdd).max()))
        Gamma = robot.S.T @ tau
        np.testing.assert_allclose(M @ (td.JbarT @ Gamma - td.mu - td.p), xdd, atol=1e-8 * (1 + np.abs(xdd).max()))


def test_task_dynamics_rejects_a_bad_jacobian(robot):
    robot.update(robot.q_nominal, np.zeros(robot.nv))
    cd = wbc.contact_dynamics(robot, [])
    with pytest.raises(ConfigError, match=f"{robot.nv} columns"):
        wbc.task_dynamics(cd, robot, np.zeros((3, robot.nv - 1)), np.zeros(3))


# --------------------------------------------------------------------------- errors
def test_constrained_dynamics_rejects_bad_tau(robot, contact_sets):
    contacts = contact_sets(robot)["two_planes"]
    q, v = robot.q_nominal, np.zeros(robot.nv)
    for bad in (np.zeros(robot.na - 1), np.zeros(robot.nv), np.zeros((robot.na, 1))):
        with pytest.raises(ConfigError, match=rf"tau must have shape \({robot.na},\)") as exc:
            wbc.constrained_dynamics(robot, contacts, q, v, bad)
        assert isinstance(exc.value, WbcError)
    bad = np.zeros(robot.na)
    bad[3] = np.nan
    with pytest.raises(ConfigError, match="not finite"):
        wbc.constrained_dynamics(robot, contacts, q, v, bad)
    with pytest.raises(ConfigError, match=r"q must have shape"):
        wbc.constrained_dynamics(robot, contacts, q[:-1], v, np.zeros(robot.na))


# --------------------------------------------------------------------------- wbc.linalg
def _psd(rng, n: int, rank: int) -> np.ndarray:
    B = rng.standard_normal((n, rank))
    return B @ B.T


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_linalg_pseudo_inverses_against_numpy(seed):
    """pinv_sym, pinv and spd_inverse_solve against numpy's SVD pseudo-inverse; the range and
    null-space bases of pinv_sym against M itself."""
    from wbc import linalg

    rng = np.random.default_rng(seed)
    M = _psd(rng, 9, 6)
    Mp, Vr, Z = linalg.pinv_sym(M, linalg.W_RANK_RTOL)
    ref = np.linalg.pinv(M, rcond=1e-8, hermitian=True)
    np.testing.assert_allclose(Mp, ref, atol=1e-10 * np.abs(ref).max())
    assert Vr.shape == (9, 6) and Z.shape == (9, 3)
    np.testing.assert_allclose(M @ Z, 0.0, atol=1e-10 * np.abs(M).max())
    np.testing.assert_allclose(Vr.T @ Vr, np.eye(6), atol=1e-12)
    R = rng.standard_normal((5, 7)) @ np.diag([1, 1, 1, 1, 1, 1e-12, 0])  # rank 5
    np.testing.assert_allclose(linalg.pinv(R, 1e-8), np.linalg.pinv(R, rcond=1e-8), atol=1e-10)
    # a threshold against a larger reference drops everything
    np.testing.assert_array_equal(linalg.pinv(R, 1e-8, ref=1e12 * np.linalg.norm(R, 2)), np.zeros((7, 5)))
    assert linalg.pinv(np.zeros((0, 4)), 1e-8).shape == (4, 0)
    # SPD: the Cholesky path is the inverse; singular: the pseudo-inverse
    B = rng.standard_normal((9, 2))
    P = _psd(rng, 9, 9) + np.eye(9)
    X, Pinv = linalg.spd_inverse_solve(P, B)
    np.testing.assert_allclose(Pinv, np.linalg.inv(P), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(X, np.linalg.solve(P, B), rtol=1e-10, atol=1e-12)
    X, Minv = linalg.spd_inverse_solve(M, B)
    np.testing.assert_allclose(Minv, ref, atol=1e-9 * np.abs(ref).max())
    # every eigenvalue below the absolute scale: a zero inverse, not the inverse of round-off
    _, tiny = linalg.spd_inverse_solve(1e-20 * P, B, scale=1.0)
    np.testing.assert_array_equal(tiny, np.zeros((9, 9)))
    with pytest.raises(np.linalg.LinAlgError):
        linalg.chol(-P)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_weighted_inverse_is_the_energy_minimiser(seed):
    """X# = M⁻¹Xᵀ(XM⁻¹Xᵀ)⁺ gives, for any F in X's range, the τ with Xτ = F of least τᵀMτ: the KKT
    solution of min ½τᵀMτ s.t. Xτ = F, solved densely; top_eig against numpy's eigenvalues."""
    from wbc import linalg

    rng = np.random.default_rng(10 + seed)
    k, r = 8, 3
    M = _psd(rng, k, k) + 0.1 * np.eye(k)
    X = rng.standard_normal((r, k))
    F = rng.standard_normal(r)
    Xs = linalg.weighted_inverse(X, np.linalg.inv(M))
    kkt = np.block([[M, X.T], [X, np.zeros((r, r))]])
    tau_ref = np.linalg.solve(kkt, np.concatenate([np.zeros(k), F]))[:k]
    np.testing.assert_allclose(Xs @ F, tau_ref, atol=1e-10 * np.abs(tau_ref).max())
    np.testing.assert_allclose(X @ Xs, np.eye(r), atol=1e-10)
    Minv = np.linalg.inv(M)
    assert linalg.top_eig(X, Minv) == pytest.approx(np.linalg.eigvalsh(X @ Minv @ X.T)[-1], rel=1e-12)
    assert linalg.top_eig(np.zeros((0, k)), Minv) == 0.0
    # a projected level with no room left (X Nᵀ ≈ 0): zero inverse against the unprojected size
    N = np.eye(k) - np.linalg.pinv(X) @ X
    XN = X @ N
    np.testing.assert_array_equal(linalg.weighted_inverse(XN, Minv, 1e-9, linalg.top_eig(X, Minv)), np.zeros((k, r)))
