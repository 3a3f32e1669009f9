"""Tests of the paper's analytic controller (wbc.controllers.analytic), against independent computations.

The references here share no code with ``wbc.dynamics``: the constrained accelerations and
contact wrenches come from pinocchio's own KKT solver (``pin.forwardDynamics`` with the stacked
contact Jacobian and drift), the achieved task accelerations from pinocchio's forward kinematics
at (q, v, q̈) (``pin.centerOfMass``, ``pin.getFrameClassicalAcceleration``), the operational-space
matrices from explicit inverses, and the energy minimiser from a KKT least-squares solve or a
null-space parametrisation.

States (``_state``): the nominal posture with every actuated joint offset by U(-0.1, 0.1) rad,
and v ~ 0.1 N(0, 1) (base included), seeded. Numbers the tests measure (errors, energies, the
clamp's task error) are printed and recorded as pytest user properties (``-rA`` or ``--junitxml``
show them).
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg

import wbc
from wbc.controllers.analytic import AnalyticController
from wbc.controllers.base import STATUSES, gravity_command
from wbc.linalg import pinv_sym, weighted_inverse

LOCAL = pin.ReferenceFrame.LOCAL
LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
ROBOTS = ("talos", "g1")
SEEDS = (0, 1, 2)


# --------------------------------------------------------------------------- fixtures, helpers
@pytest.fixture(scope="module", params=ROBOTS)
def robots(request) -> SimpleNamespace:
    """Each robot in turn, twice: ``limited`` with its real torque limits and ``unlimited`` with
    them lifted (×1e6).

    At the perturbed random states the commanded torques sometimes exceed a limit (G1's 35 N·m
    ankles; Talos' ankles in single support, where the CoM is not above the stance foot), and the
    clipped torque can then meet neither f* nor the contact conditions. The tests of the model's
    algebra therefore run on the unlimited copy; clipping is reported by ``info['saturated']`` and
    checked at the nominal state with the real limits (``test_nominal_state_within_the_real_limits``).
    """
    limited = wbc.load_robot(request.param)
    unlimited = wbc.load_robot(request.param)
    unlimited.tau_max = unlimited.tau_max * 1e6
    return SimpleNamespace(limited=limited, unlimited=unlimited)


@pytest.fixture(scope="module")
def humanoid(robots) -> wbc.RobotModel:
    """The robot with its real torque limits."""
    return robots.limited


@pytest.fixture(scope="module")
def unlimited(robots) -> wbc.RobotModel:
    """The robot with its torque limits lifted, to test the algebra apart from the final clipping."""
    return robots.unlimited


def _state(robot: wbc.RobotModel, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Nominal posture + U(±0.1) rad joint offsets, v ~ 0.1 N(0, 1); seeded."""
    rng = np.random.default_rng(1000 + seed)
    q = robot.q_nominal.copy()
    q[robot.nq - robot.na :] += rng.uniform(-0.1, 0.1, robot.na)
    v = 0.1 * rng.standard_normal(robot.nv)
    return q, v


def _setup(robots, support: str, seed: int):
    """(robot, q, v, contacts, tasks) at a random state, torque limits lifted: double support with
    CoM + torso, or single support on the left foot with CoM + torso + the right foot's pose."""
    r = robots.unlimited
    q, v = _state(r, seed)
    r.update(q, v)
    if support == "double":
        return r, q, v, _feet(r), _tasks(r, seed)
    return r, q, v, _feet(r, ("left",)), _tasks(r, seed, swing="right")


def _feet(robot, which=("left", "right"), **kw) -> list[wbc.Contact]:
    lx, ly = robot.sole_size
    return [wbc.PlaneContact(robot.foot(s), lx, ly, **kw) for s in which]


def _tasks(robot, seed: int, *, swing: str | None = None) -> list[wbc.Task]:
    """CoM + torso orientation (+ the swing foot's pose) with references near the current state,
    so that f* = ẍ_ref + Kd ė + Kp e has all three parts."""
    rng = np.random.default_rng(2000 + seed)
    com = wbc.ComTask()
    com.set_reference(
        robot.com + 0.01 * rng.standard_normal(3), velocity=0.02 * rng.standard_normal(3),
        acceleration=0.1 * rng.standard_normal(3),
    )
    torso = wbc.FrameTask(robot.profile.torso, "orientation", kp=50.0)
    oMt = robot.placement(robot.profile.torso)
    torso.set_reference(oMt.rotation @ pin.exp3(0.02 * rng.standard_normal(3)))
    tasks: list[wbc.Task] = [com, torso]
    if swing is not None:
        foot = wbc.FrameTask(robot.foot(swing), "pose")
        oMf = robot.placement(robot.foot(swing))
        foot.set_reference(
            pin.SE3(
                oMf.rotation @ pin.exp3(0.02 * rng.standard_normal(3)), oMf.translation + np.array([0.0, 0.0, 0.02])
            ),
            acceleration=0.1 * rng.standard_normal(6),
        )
        tasks.append(foot)
    return tasks


def _contact_terms_pin(robot, data, contacts):
    """Stacked Jc (m, nv) and drift J̇c v (m,) straight from pinocchio (LOCAL, classical acceleration)."""
    Js, ds = [], []
    for c in contacts:
        fid = robot.model.getFrameId(c.frame)
        Js.append(pin.getFrameJacobian(robot.model, data, fid, LOCAL)[c.rows])
        ds.append(pin.getFrameClassicalAcceleration(robot.model, data, fid, LOCAL).vector[c.rows])
    return np.vstack(Js), np.concatenate(ds)


def _pin_dynamics(robot, contacts, q, v, tau) -> tuple[np.ndarray, np.ndarray]:
    """(q̈, stacked f) by pinocchio's KKT contact solver: A q̈ + b + g = Sᵀτ + Jcᵀ f, Jc q̈ + J̇c v = 0."""
    m = robot.model
    d = m.createData()
    pin.forwardKinematics(m, d, q, v, np.zeros(robot.nv))
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    Jc, drift = _contact_terms_pin(robot, d, contacts)
    Gamma = np.zeros(robot.nv)
    Gamma[robot.n_base :] = tau
    qdd = pin.forwardDynamics(m, d, q, v, Gamma, Jc, drift)
    return qdd.copy(), d.lambda_c.copy()  # pinocchio's λ is the force on the robot: our sign


def _achieved(robot, task, q, v, qdd) -> np.ndarray:
    """ẍ of a ComTask / FrameTask at (q, v, q̈) from pinocchio's forward kinematics."""
    m = robot.model
    d = m.createData()
    if isinstance(task, wbc.ComTask):
        pin.centerOfMass(m, d, q, v, qdd)
        return d.acom[0][task.idx].copy()
    if isinstance(task, wbc.FrameTask):
        pin.forwardKinematics(m, d, q, v, qdd)
        pin.updateFramePlacements(m, d)
        fid = m.getFrameId(task.frame)
        return pin.getFrameClassicalAcceleration(m, d, fid, LWA).vector[task.rows].copy()
    raise TypeError(task)


def _task_acc_error(robot, contacts, tasks, q, v, tau) -> float:
    """max |ẍ - f*| over the tasks, ẍ from pinocchio's contact dynamics at tau."""
    qdd, _ = _pin_dynamics(robot, contacts, q, v, tau)
    robot.update(q, v)
    return max(float(np.max(np.abs(_achieved(robot, t, q, v, qdd) - t.desired_acceleration(robot)))) for t in tasks)


def _explicit_terms(robot, contacts, J):
    """W (27) and X = J̄ᵀSᵀ (23) by explicit inverses (the paper's formulas, (5)-(16))."""
    A = robot.A
    Ai = np.linalg.inv(A)
    Jc, _ = wbc.contacts.stack_terms(robot, contacts)
    Lc = np.linalg.inv(Jc @ Ai @ Jc.T)
    Pc = Jc.T @ Lc @ Jc @ Ai  # (11)
    N = np.eye(robot.nv) - Pc
    S = robot.S
    W = S @ Ai @ N @ S.T
    Lam = np.linalg.inv(J @ Ai @ N @ J.T)
    X = Lam @ J @ Ai @ N @ S.T
    return W, X


def _report(record_property, name: str, value) -> None:
    record_property(name, value)
    print(f"{name} = {value}")


def _stacked(robot, tasks):
    J = np.vstack([t.jacobian(robot) for t in tasks])
    dJ = np.concatenate([t.drift(robot) for t in tasks])
    fs = np.concatenate([t.desired_acceleration(robot) for t in tasks])
    return J, dJ, fs


# --------------------------------------------------------------------------- 1. ẍ = f* (31)
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("support", ["double", "single"])
def test_task_acceleration_equals_f_star(robots, seed, support, record_property):
    """Perfect model, no clamp: the constrained dynamics driven by cmd.tau give ẍ = f* (31)."""
    r, q, v, contacts, tasks = _setup(robots, support, seed)
    cmd = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks)
    assert cmd.status == "ok", cmd.info
    assert cmd.info["saturated"] == 0
    err = _task_acc_error(r, contacts, tasks, q, v, cmd.tau)
    _report(record_property, f"task_acc_error[{r.name},{support},{seed}]", err)
    assert err < 1e-8
    # the command's own q̈ and wrenches are the constrained dynamics at its torque
    qdd, f = _pin_dynamics(r, contacts, q, v, cmd.tau)
    np.testing.assert_allclose(cmd.qdd, qdd, atol=1e-8)
    np.testing.assert_allclose(np.concatenate(cmd.wrenches), f, atol=1e-6)
    qdd_w, f_w = wbc.constrained_dynamics(r, contacts, q, v, cmd.tau)
    np.testing.assert_allclose(qdd_w, qdd, atol=1e-8)


@pytest.mark.parametrize("support", ["double", "single"])
def test_nominal_state_within_the_real_limits(humanoid, support, record_property):
    """With the real torque limits, at the nominal posture (v = 0, small task offsets; single support
    on the left foot with the CoM first shifted over it by the tasks' references): nothing saturates,
    and ẍ = f*."""
    r = humanoid
    if r.name == "g1" and support == "single":
        pytest.skip("G1 at its nominal posture: the CoM is 0.12 m beside the stance foot, ~39 N·m > 35 N·m ankle "
                    "roll (the binding limit: test_analytic_limits.py::test_g1_on_one_foot_at_its_real_limits)")
    q, v = r.q_nominal.copy(), np.zeros(r.nv)
    r.update(q, v)
    if support == "double":
        contacts, tasks = _feet(r), _tasks(r, 0)
    else:
        contacts, tasks = _feet(r, ("left",)), _tasks(r, 0, swing="right")
        for t in tasks:  # hold: ẍ_ref = 0, references at the current state
            t.ref_acc = np.zeros(t.dim)
        tasks[0].set_reference(r.com)
    cmd = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks)
    assert cmd.info["saturated"] == 0, cmd.info
    assert cmd.status == "ok"
    err = _task_acc_error(r, contacts, tasks, q, v, cmd.tau)
    _report(record_property, f"task_acc_error[{r.name},{support},nominal,real limits]", err)
    assert err < 1e-8


def test_unclamped_controller_matches_reaction_force_control_when_nothing_is_violated(talos):
    """At the nominal standing state no contact condition is violated: the clamp changes nothing."""
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    contacts = _feet(r)
    com = wbc.ComTask()
    com.set_reference(r.com)
    tasks = [com, wbc.PostureTask(r)]
    a = AnalyticController(reaction_force_control=True).compute(r, contacts, tasks)
    b = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks)
    assert a.status == b.status == "ok"
    assert a.info["clamped_rows"] == 0
    np.testing.assert_array_equal(a.tau, b.tau)


@pytest.mark.parametrize("seed", SEEDS)
def test_strict_priority_with_a_level_the_one_above_leaves_no_room_for(unlimited, seed):
    """Three levels: CoM (0), a rival CoM-x target (1), torso orientation (2). Level 1 lies entirely
    in the span of level 0: it must get nothing (not the inverse of round-off), level 0 and level 2
    are met exactly, and the status says that a task was not met."""
    r = unlimited
    q, v = _state(r, seed)
    r.update(q, v)
    contacts = _feet(r)
    com, torso = _tasks(r, seed)
    rival = wbc.ComTask(axes="x", priority=1)
    rival.set_reference(r.com + np.array([0.2, 0.0, 0.0]))
    torso.priority = 2
    cmd = AnalyticController(reaction_force_control=False).compute(r, contacts, [com, rival, torso])
    assert cmd.info["saturated"] == 0
    assert cmd.status == "degraded"
    qdd, _ = _pin_dynamics(r, contacts, q, v, cmd.tau)
    r.update(q, v)
    for t in (com, torso):
        assert np.max(np.abs(_achieved(r, t, q, v, qdd) - t.desired_acceleration(r))) < 1e-8, t
    assert np.max(np.abs(_achieved(r, rival, q, v, qdd) - rival.desired_acceleration(r))) > 1e-3
    # the rival changed nothing: same torque as without it
    ref = AnalyticController(reaction_force_control=False).compute(r, contacts, [com, torso])
    assert ref.status == "ok"
    np.testing.assert_allclose(cmd.tau, ref.tau, atol=1e-6 * np.abs(ref.tau).max())


# --------------------------------------------------------------------------- 2. X X# = I
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("support", ["double", "single"])
def test_generalised_inverse(robots, seed, support, record_property):
    """X = J̄ᵀSᵀ from task_dynamics matches the paper's explicit formulas; X# = W⁺Xᵀ(XW⁺Xᵀ)⁻¹
    satisfies X X# = I and X# X is a projector; the controller's torque is X# F."""
    r, q, v, contacts, tasks = _setup(robots, support, seed)
    J, dJ, fs = _stacked(r, tasks)
    cd = wbc.contact_dynamics(r, contacts)
    td = wbc.task_dynamics(cd, r, J, dJ)
    X = td.JbarT @ r.S.T
    W = r.S @ cd.Phi @ r.S.T
    W_ref, X_ref = _explicit_terms(r, contacts, J)
    np.testing.assert_allclose(W, W_ref, atol=1e-9 * np.abs(W_ref).max())
    np.testing.assert_allclose(X, X_ref, atol=1e-9 * np.abs(X_ref).max())
    Wp = np.linalg.pinv(0.5 * (W + W.T), rcond=1e-8, hermitian=True)
    Xs = Wp @ X.T @ np.linalg.inv(X @ Wp @ X.T)
    eye_err = float(np.max(np.abs(X @ Xs - np.eye(X.shape[0]))))
    _report(record_property, f"XX#-I[{r.name},{support},{seed}]", eye_err)
    assert eye_err < 1e-9
    P = Xs @ X
    np.testing.assert_allclose(P @ P, P, atol=1e-9)
    # the module's helper is the same inverse
    np.testing.assert_allclose(weighted_inverse(X, pinv_sym(W, 1e-8)[0], 1e-9), Xs, atol=1e-9 * np.abs(Xs).max())
    # and the controller (no posture, no internal forces, no clamp) commands exactly X# F
    F = td.Lambda @ fs + td.mu + td.p
    cmd = AnalyticController(reaction_force_control=False, internal_forces=False).compute(r, contacts, tasks)
    np.testing.assert_allclose(cmd.tau, Xs @ F, atol=1e-8 * max(1.0, np.abs(Xs @ F).max()))


# --------------------------------------------------------------------------- 3. least acceleration energy
def _energy_independent(robot, contacts, q, v, tau) -> float:
    """½ q̈_τᵀ A q̈_τ (24) with q̈_τ the part of q̈ that τ causes, from pinocchio's contact dynamics."""
    qdd1, _ = _pin_dynamics(robot, contacts, q, v, tau)
    qdd0, _ = _pin_dynamics(robot, contacts, q, v, np.zeros(robot.na))
    a = qdd1 - qdd0
    robot.update(q, v)
    return 0.5 * float(a @ robot.A @ a)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("support", ["double", "single"])
def test_least_acceleration_energy(robots, seed, support, record_property):
    r, q, v, contacts, tasks = _setup(robots, support, seed)
    J, dJ, fs = _stacked(r, tasks)
    W, X = _explicit_terms(r, contacts, J)
    W = 0.5 * (W + W.T)
    cd = wbc.contact_dynamics(r, contacts)
    td = wbc.task_dynamics(cd, r, J, dJ)
    F = td.Lambda @ fs + td.mu + td.p
    k, nx = r.na, X.shape[0]

    cmd = AnalyticController(reaction_force_control=False, internal_forces=False).compute(r, contacts, tasks)
    assert cmd.status == "ok" and cmd.info["saturated"] == 0
    tau = cmd.tau
    E = 0.5 * tau @ W @ tau
    # (26): ½ τᵀWτ is the acceleration energy ½ q̈ᵀAq̈ of the motion τ causes
    E_ind = _energy_independent(r, contacts, q, v, tau)
    assert abs(E - E_ind) < 1e-8 * E_ind

    # (a) KKT of min ½τᵀWτ s.t. Xτ = F, least-squares: the min-norm (τ, λ) has the min-norm τ
    K = np.block([[W, X.T], [X, np.zeros((nx, nx))]])
    tau_kkt = np.linalg.lstsq(K, np.concatenate([np.zeros(k), F]), rcond=None)[0][:k]
    # (b) null-space parametrisation τ = τp + N y, τp ⊥ N y: min-norm y among the minimisers
    tau_p = np.linalg.lstsq(X, F, rcond=None)[0]
    N = scipy.linalg.null_space(X)
    y = np.linalg.lstsq(N.T @ W @ N, -N.T @ W @ tau_p, rcond=1e-12)[0]
    tau_ns = tau_p + N @ y
    # (c) the W-weighted form, which DESIGN.md says is not the minimiser
    tau_W = W @ X.T @ np.linalg.solve(X @ W @ X.T, F)
    for t in (tau_kkt, tau_ns, tau_W):
        assert np.max(np.abs(X @ t - F)) < 1e-6 * np.abs(F).max()
    E_kkt, E_ns, E_W = (0.5 * t @ W @ t for t in (tau_kkt, tau_ns, tau_W))
    tag = f"[{r.name},{support},{seed}]"
    _report(record_property, f"energy_analytic{tag}", E)
    _report(record_property, f"energy_direct{tag}", min(E_kkt, E_ns))
    _report(record_property, f"energy_W_weighted{tag}", E_W)
    assert E <= min(E_kkt, E_ns) * (1 + 1e-9) + 1e-12
    assert E_W > 1.01 * E  # not the minimiser
    # the 2-norm tie-break (W rank deficient in double support): the least-norm minimiser
    scale = np.linalg.norm(tau)
    np.testing.assert_allclose(tau, tau_kkt, atol=1e-7 * scale)
    np.testing.assert_allclose(tau, tau_ns, atol=1e-7 * scale)
    _, _, Z = pinv_sym(W, 1e-8)
    if support == "double":
        assert Z.shape[1] == 6
        # every minimiser is τ + z, z ∈ null(W): same F, same energy, larger norm
        z = Z @ np.random.default_rng(seed).standard_normal(6) * 10.0
        assert np.max(np.abs(X @ z)) < 1e-8 * np.abs(X).max() * np.abs(z).max()
        assert abs(0.5 * (tau + z) @ W @ (tau + z) - E) < 1e-8 * E
        assert np.linalg.norm(tau + z) > np.linalg.norm(tau)
    else:
        assert Z.shape[1] == 0


def test_rank_of_W_and_its_eigenvalue_gap(unlimited, record_property):
    """W = S A⁻¹(I-Pc)Sᵀ: rank na - 6 in double support (26 of 32 for Talos), full in single
    support; the gap between the null and the kept eigenvalues spans many decades."""
    r = unlimited
    for seed in SEEDS:
        q, v = _state(r, seed)
        r.update(q, v)
        for contacts, null in ((_feet(r), 6), (_feet(r, ("left",)), 0)):
            J = r.Jcom
            W, _ = _explicit_terms(r, contacts, J)
            w = np.linalg.eigvalsh(0.5 * (W + W.T))
            w_rel = w / w[-1]
            kept_min = w_rel[null]
            if null:
                null_max = float(np.max(np.abs(w_rel[:null])))
                _report(record_property, f"W_gap[{r.name},{seed}]", (null_max, float(kept_min)))
                assert null_max < 1e-13
            assert kept_min > 1e-6
            Wp, Vr, Z = pinv_sym(0.5 * (W + W.T), 1e-8)
            assert Vr.shape[1] == r.na - null and Z.shape[1] == null
            if r.name == "talos" and null:
                assert (Vr.shape[1], r.na) == (26, 32)


@pytest.mark.parametrize("rank_tol", [1e-14, 1e-12, 1e-8, 1e-6])
def test_rank_tol_inside_the_gap_changes_nothing(talos, rank_tol):
    r = talos
    q, v = _state(r, 0)
    r.update(q, v)
    contacts, tasks = _feet(r), _tasks(r, 0)
    ref = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks)
    cmd = AnalyticController(reaction_force_control=False, rank_tol=rank_tol).compute(r, contacts, tasks)
    assert cmd.info["w_rank"] == 26 and cmd.status == "ok"
    np.testing.assert_allclose(cmd.tau, ref.tau, atol=1e-8 * np.abs(ref.tau).max())
    assert _task_acc_error(r, contacts, tasks, q, v, cmd.tau) < 1e-8


@pytest.mark.parametrize("rank_tol, rank_cmp", [(1e-20, "above"), (1e-3, "below")])
def test_rank_tol_outside_the_gap_breaks_the_task(talos, rank_tol, rank_cmp, record_property):
    """Below the round-off floor W⁺ inverts noise; above the gap it drops motion directions. Either way
    the task is missed, and the status says so (not 'ok')."""
    r = talos
    q, v = _state(r, 0)
    r.update(q, v)
    contacts, tasks = _feet(r), _tasks(r, 0)
    cmd = AnalyticController(reaction_force_control=False, rank_tol=rank_tol).compute(r, contacts, tasks)
    rank = cmd.info["w_rank"]
    assert rank > 26 if rank_cmp == "above" else rank < 26
    err = _task_acc_error(r, contacts, tasks, q, v, cmd.tau)
    _report(record_property, f"task_acc_error[rank_tol={rank_tol:g},rank={rank}]", err)
    assert err > 1e-4
    assert cmd.status == "degraded"


# --------------------------------------------------------------------------- 4. posture in the null space
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("support", ["double", "single"])
def test_posture_changes_no_task_acceleration(robots, seed, support, record_property):
    r, q, v, contacts, tasks = _setup(robots, support, seed)
    ctl = AnalyticController(reaction_force_control=False)
    p1 = wbc.PostureTask(r)
    p2 = wbc.PostureTask(r, kp=40.0)
    p2.set_reference(p1.ref_pos + np.random.default_rng(seed).uniform(-0.3, 0.3, r.na))
    taus, accs = [], []
    for extra in ([], [p1], [p2]):
        r.update(q, v)
        cmd = ctl.compute(r, contacts, tasks + extra)
        assert cmd.status == "ok" and cmd.info["saturated"] == 0
        qdd, _ = _pin_dynamics(r, contacts, q, v, cmd.tau)
        r.update(q, v)
        taus.append(cmd.tau)
        accs.append(np.concatenate([_achieved(r, t, q, v, qdd) for t in tasks]))
    d_acc = max(float(np.max(np.abs(a - accs[0]))) for a in accs[1:])
    d_tau = min(float(np.linalg.norm(taus[i] - taus[j])) for i, j in ((0, 1), (0, 2), (1, 2)))
    _report(record_property, f"posture_task_acc_change[{r.name},{support},{seed}]", d_acc)
    assert d_acc < 1e-8
    assert d_tau > 1e-2  # the posture did act


def test_posture_moves_the_joints_toward_its_reference(talos):
    """The null-space posture torque is not inert: with no task above it, it yields the posture's f*
    where the contacts allow (the joints' accelerations point toward the reference)."""
    r = talos
    q, v = r.q_nominal.copy(), np.zeros(r.nv)
    r.update(q, v)
    contacts = _feet(r)
    post = wbc.PostureTask(r, joints=["arm_left_4_joint", "arm_right_4_joint", "head_1_joint"])
    post.set_reference(post.ref_pos + np.array([0.3, -0.3, 0.2]))
    cmd = AnalyticController(reaction_force_control=False).compute(r, contacts, [post])
    qdd, _ = _pin_dynamics(r, contacts, q, v, cmd.tau)
    r.update(q, v)
    np.testing.assert_allclose(qdd[post.iv], post.desired_acceleration(r), rtol=1e-6, atol=1e-6)


# --------------------------------------------------------------------------- 5. internal forces
def _perpendicular_moments(robot, contacts, wrenches) -> float:
    """Largest foot moment component perpendicular to the axis from the foot to the other foot."""
    out = 0.0
    for i, (c, f) in enumerate(zip(contacts, wrenches, strict=True)):
        other = contacts[1 - i]
        oMc = robot.data.oMf[robot.model.getFrameId(c.frame)]
        p_other = robot.data.oMf[robot.model.getFrameId(other.frame)].translation
        u = oMc.rotation.T @ (p_other - oMc.translation)
        u /= np.linalg.norm(u)
        m = c.wrench6(f)[3:]
        out = max(out, float(np.linalg.norm(m - (m @ u) * u)))
    return out


@pytest.mark.parametrize("seed", SEEDS)
def test_internal_forces_zero_the_foot_moments(unlimited, seed, record_property):
    r = unlimited
    q, v = _state(r, seed)
    r.update(q, v)
    contacts, tasks = _feet(r), _tasks(r, seed) + [wbc.PostureTask(r)]
    on = AnalyticController(reaction_force_control=False, internal_forces=True).compute(r, contacts, tasks)
    off = AnalyticController(reaction_force_control=False, internal_forces=False).compute(r, contacts, tasks)
    assert on.status == off.status == "ok"
    assert on.info["saturated"] == off.info["saturated"] == 0
    _, f_on = _pin_dynamics(r, contacts, q, v, on.tau)
    qdd_off, f_off = _pin_dynamics(r, contacts, q, v, off.tau)
    r.update(q, v)
    w_on = wbc.contacts.split(contacts, f_on)
    m_on = _perpendicular_moments(r, contacts, w_on)
    m_off = _perpendicular_moments(r, contacts, wbc.contacts.split(contacts, f_off))
    _report(record_property, f"perp_moment[{r.name},{seed}]", (m_on, m_off))
    assert m_on < 1e-6
    assert m_off > 1e-2  # without the choice, the moments are not zero: the check can fail
    np.testing.assert_allclose(np.concatenate(on.wrenches), f_on, atol=1e-6)
    # the tasks are unchanged: the internal torque lies in null(W) and moves nothing
    qdd_on, _ = _pin_dynamics(r, contacts, q, v, on.tau)
    np.testing.assert_allclose(qdd_on, qdd_off, atol=1e-8)
    r.update(q, v)
    W, _ = _explicit_terms(r, contacts, r.Jcom)
    dtau = on.tau - off.tau
    assert np.linalg.norm(W @ dtau) < 1e-9 * np.linalg.norm(W) * np.linalg.norm(dtau)
    assert np.linalg.norm(dtau) > 1e-2


def test_internal_forces_at_nominal_standing(talos):
    """Feet side by side at the nominal posture: only the moment about the axis joining the feet
    remains (the soles are rolled by ~0.002 rad in Talos' half-sitting, so that axis has a small z
    component in the sole frame: mz ≈ 0.0017 my, mx = 0)."""
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    contacts = _feet(r)
    com = wbc.ComTask()
    com.set_reference(r.com)
    cmd = AnalyticController().compute(r, contacts, [com, wbc.PostureTask(r)])
    assert cmd.status == "ok"
    assert _perpendicular_moments(r, contacts, cmd.wrenches) < 1e-6
    for f in cmd.wrenches:
        assert abs(f[3]) < 1e-6 and abs(f[5]) < 0.01 * abs(f[4]) + 1e-6
    fz = sum(f[2] for f in cmd.wrenches)
    assert fz == pytest.approx(r.mass * 9.81, rel=1e-3)


# --------------------------------------------------------------------------- 6. reaction-force control
def _check_conditions(contacts, wrenches, tol=1e-6) -> float:
    """Assert C f <= d + tol and the exact margins >= -tol for every contact; return the worst C f - d."""
    worst = -np.inf
    for c, f in zip(contacts, wrenches, strict=True):
        C, d = c.inequalities()
        worst = max(worst, float(np.max(C @ f - d)))
        assert np.all(C @ f <= d + tol), (c.name, C @ f - d)
        margins = c.margins(f)
        assert min(margins.values()) >= -tol, (c.name, margins)
    return worst


SCENARIOS = ("lateral_low_mu", "forward_com_acc", "ramped_fz", "single_support")


def _scenario(robot, name: str):
    """(contacts, tasks) that violate the contact conditions without reaction-force control."""
    com = wbc.ComTask()
    com.set_reference(robot.com)
    torso = wbc.FrameTask(robot.profile.torso, "orientation")
    torso.set_reference(robot.placement(robot.profile.torso))
    tasks = [com, torso, wbc.PostureTask(robot)]
    if name == "lateral_low_mu":  # 2 m/s² sideways needs 0.2 g of friction: μ = 0.2 gives 0.14 g
        contacts = _feet(robot, mu=0.2)
        com.ref_acc = np.array([0.0, 2.0, 0.0])
    elif name == "forward_com_acc":  # the CoP must leave the soles' front edges
        contacts = _feet(robot)
        com.ref_acc = np.array([2.5, 0.0, 0.0])
    elif name == "ramped_fz":  # the right contact is being broken: fz <= 5 % of ramp_force
        contacts = _feet(robot)
        contacts[1].ramp = 0.05
    elif name == "single_support":  # CoM between the feet, only the left foot down: CoP clamp
        contacts = _feet(robot, ("left",))
    else:
        raise ValueError(name)
    return contacts, tasks


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_clamp_keeps_every_wrench_inside_its_conditions(unlimited, scenario, seed, record_property):
    r = unlimited
    q, v = _state(r, seed)
    r.update(q, v)
    contacts, tasks = _scenario(r, scenario)
    raw = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks)
    violated = any(
        np.any(c.inequalities()[0] @ f > c.inequalities()[1] + 1e-6)
        for c, f in zip(contacts, raw.wrenches, strict=True)
    )
    assert violated, "the scenario must violate a contact condition without the clamp"
    r.update(q, v)
    cmd = AnalyticController().compute(r, contacts, tasks)
    assert cmd.status == "clamped" and cmd.info["clamped_rows"] > 0
    assert cmd.info["saturated"] == 0
    worst_cmd = _check_conditions(contacts, cmd.wrenches)
    # recomputed from (9) with cmd.tau, and by pinocchio's contact solver
    _, f_wbc = wbc.constrained_dynamics(r, contacts, q, v, cmd.tau)
    _check_conditions(contacts, f_wbc)
    _, f_pin = _pin_dynamics(r, contacts, q, v, cmd.tau)
    worst_pin = _check_conditions(contacts, wbc.contacts.split(contacts, f_pin))
    if scenario == "ramped_fz":
        assert f_pin[contacts[0].dim + 2] <= contacts[1].fz_upper() + 1e-6
    if scenario == "single_support":
        assert contacts[0].cop_margin(f_pin) >= -1e-9
    # what the clamp costs the tasks (the unclamped controller meets them exactly)
    err = _task_acc_error(r, contacts, tasks[:2], q, v, cmd.tau)
    err_raw = _task_acc_error(r, contacts, tasks[:2], q, v, raw.tau)
    tag = f"[{r.name},{scenario},{seed}]"
    _report(record_property, f"clamp_task_acc_error{tag}", err)
    _report(record_property, f"clamp_rows{tag}", cmd.info["clamped_rows"])
    _report(record_property, f"clamp_worst_Cf_minus_d{tag}", (worst_cmd, worst_pin))
    assert err_raw < 1e-8
    assert cmd.info["task_acc_error"] == pytest.approx(err, abs=1e-6)
    if scenario == "single_support":
        # CoM and torso (6 rows) beside the 3 clamped CoP/torsion rows leave room in 32 (29) torques:
        # the compensation in the null space of the contact-force control (end of III.C) restores them
        assert err < 1e-8


@pytest.mark.parametrize("scenario", ["lateral_low_mu", "ramped_fz", "single_support"])
def test_clamp_within_the_real_torque_limits(talos, scenario, record_property):
    """At the nominal posture (v = 0) the clamped torques fit Talos' limits, and the conditions hold."""
    r = talos
    q, v = r.q_nominal.copy(), np.zeros(r.nv)
    r.update(q, v)
    contacts, tasks = _scenario(r, scenario)
    cmd = AnalyticController().compute(r, contacts, tasks)
    assert cmd.status == "clamped" and cmd.info["saturated"] == 0
    _, f_pin = _pin_dynamics(r, contacts, q, v, cmd.tau)
    _check_conditions(contacts, wbc.contacts.split(contacts, f_pin))
    err = _task_acc_error(r, contacts, tasks[:2], q, v, cmd.tau)
    _report(record_property, f"clamp_task_acc_error[talos,nominal,{scenario}]", err)
    if scenario in ("ramped_fz", "single_support"):
        assert err < 1e-8  # the clamp's disturbance is fully compensated here
    if scenario == "lateral_low_mu":
        # friction bounds the total lateral force: the CoM cannot get its 2 m/s²
        total_fy = sum(f[1] for f in wbc.contacts.split(contacts, f_pin))
        mu_p = contacts[0].mu_pyramid
        fz = sum(f[2] for f in wbc.contacts.split(contacts, f_pin))
        assert abs(total_fy) <= mu_p * fz + 1e-6
        assert err > 0.5


# --------------------------------------------------------------------------- 8. status and failure
def test_nan_reference_gives_failed_status_and_finite_torque(talos):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    contacts = _feet(r)
    com = wbc.ComTask()
    com.set_reference(r.com)
    ctl = AnalyticController()
    first = ctl.compute(r, contacts, [com])
    assert first.status == "ok"
    com.set_reference(np.array([np.nan, 0.0, 1.0]))
    cmd = ctl.compute(r, contacts, [com])  # must not raise
    assert cmd.status == "failed" and not cmd.ok
    assert np.all(np.isfinite(cmd.tau)) and cmd.tau.shape == (r.na,)
    np.testing.assert_array_equal(cmd.tau, first.tau)  # the safe fallback: the last good torque
    assert "error" in cmd.info and ctl.failures == 1
    # the controller recovers at the next good step
    com.set_reference(r.com)
    assert ctl.compute(r, contacts, [com]).status == "ok"


@pytest.mark.parametrize("bad", ["nan_posture", "inf_acc", "nan_jacobian"])
def test_bad_task_values_are_a_status_not_an_exception(talos, bad):
    """Non-finite task values are a numerical failure: status ``failed`` and, with no good step
    yet, the base's fallback: gravity compensation of the static contact solution."""
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    contacts = _feet(r)
    com = wbc.ComTask()
    com.set_reference(r.com)
    post = wbc.PostureTask(r)
    tasks: list = [com, post]
    if bad == "nan_posture":
        ref = post.ref_pos.copy()
        ref[3] = np.nan
        post.set_reference(ref)
    elif bad == "inf_acc":
        com.ref_acc = np.array([0.0, np.inf, 0.0])
    else:

        class Broken(wbc.ComTask):
            def jacobian(self, robot):
                J = super().jacobian(robot).copy()
                J[0, 0] = np.nan
                return J

        tasks = [Broken()]
    ctl = AnalyticController()
    cmd = ctl.compute(r, contacts, tasks)
    assert cmd.status == "failed"
    assert cmd.status in STATUSES
    tau_g, wr_g = gravity_command(r, contacts)
    assert np.all(np.isfinite(cmd.tau)) and np.linalg.norm(cmd.tau) > 1.0  # not zero torques
    np.testing.assert_array_equal(cmd.tau, tau_g)  # no good step yet: the gravity fallback
    assert cmd.info["fallback"] == "gravity"
    assert len(cmd.wrenches) == len(contacts)
    np.testing.assert_array_equal(np.concatenate(cmd.wrenches), np.concatenate(wr_g))


def test_wrong_shaped_jacobian_raises(talos):
    """A programming error (a Jacobian one column short) raises, naming the task and the shapes:
    it is never turned into a failure status with zero or gravity torques."""
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))

    class Broken(wbc.ComTask):
        def jacobian(self, robot):
            return super().jacobian(robot)[:, :-1]

    with pytest.raises(wbc.ConfigError, match=rf"'com'.*jacobian.*\(3, {r.nv - 1}\).*\(3, {r.nv}\)"):
        AnalyticController().compute(r, _feet(r), [Broken()])


def test_every_status_is_a_known_one(talos):
    r = talos
    q, v = _state(r, 0)
    r.update(q, v)
    for contacts, tasks in (_scenario(r, "single_support"), (_feet(r), _tasks(r, 0))):
        cmd = AnalyticController().compute(r, contacts, tasks)
        assert cmd.status in STATUSES
        assert set(cmd.timings) >= {"build", "solve"} and all(t >= 0 for t in cmd.timings.values())


@pytest.mark.parametrize("kw", [{"rank_tol": 0.0}, {"rank_tol": 1.0}, {"clamp_iterations": 0}, {"degraded_tol": 0.0}])
def test_bad_construction_raises_config_error(kw):
    with pytest.raises(wbc.ConfigError):
        AnalyticController(**kw)


def test_registry_builds_the_analytic_controller():
    pytest.importorskip("wbc.controllers.qp", reason="the registry imports every built-in controller")
    from wbc.controllers import make_controller

    assert isinstance(make_controller("analytic", reaction_force_control=False), AnalyticController)


def test_clamp_margin_drives_violated_rows_inside_their_boundary(unlimited):
    """clamp_margin = 0 targets the boundary (the paper); > 0 leaves a margin inside it."""
    r = unlimited
    q, v = _state(r, 0)
    r.update(q, v)
    contacts, tasks = _scenario(r, "lateral_low_mu")
    raw = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks)
    was_violated = [c.inequalities()[0] @ f > c.inequalities()[1] + 1e-6 for c, f in zip(contacts, raw.wrenches,
                                                                                        strict=True)]

    def slack(margin):
        """C f - d over f_z (at least 1 N) on the rows the unclamped torque violated."""
        r.update(q, v)
        cmd = AnalyticController(clamp_margin=margin).compute(r, contacts, tasks)
        assert cmd.status == "clamped"
        out = [(c.inequalities()[0] @ f - c.inequalities()[1])[m] / max(f[2], 1.0)
               for c, f, m in zip(contacts, cmd.wrenches, was_violated, strict=True)]
        return np.concatenate(out)

    at_boundary, inside = slack(0.0), slack(0.05)
    assert at_boundary.size > 0
    np.testing.assert_allclose(at_boundary, 0.0, atol=1e-8)
    # no clamped row outside, and the rows of contacts that carried load are pulled inside
    # (the inset is relative to the pre-clamp normal force: zero for a contact that was pulled)
    assert np.all(inside <= 1e-8), inside
    assert inside.sum() < at_boundary.sum() - 1e-3
    with pytest.raises(wbc.ConfigError):
        AnalyticController(clamp_margin=-0.1)
