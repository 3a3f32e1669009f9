"""Tests of the QP controller (wbc.controllers.qp), against independent computations.

* No inequality active: the torques equal the analytic controller's (wbc.controllers.analytic)
  to 1 % (measured ~1e-4), and, independently of it, the accelerations meet the tasks and the
  wrenches equal the contact-consistent wrenches (9) of the returned torque (wbc.dynamics).
* Inequalities active: every wrench satisfies its contact's exact conditions
  (``Contact.margins``) and the dynamics A q̈ + b + g = Sᵀτ + Jcᵀf holds to 1e-6.
* Every back-end agrees with a reference solve by an exact active-set method (quadprog).
* Infeasible requests give a failure status, a finite torque and a counted failure.

States (``_state``): Talos' nominal posture with every actuated joint offset by 0.02 N(0, 1)
rad and v ~ 0.02 N(0, 1), seeded, the contacts anchored where the feet are; the task
references are offsets of the current values, so the demanded accelerations are moderate.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.contacts import split
from wbc.controllers import make_controller
from wbc.controllers.analytic import AnalyticController
from wbc.controllers.base import STATUSES, reference_split
from wbc.controllers.qp import QpController
from wbc.dynamics import contact_dynamics
from wbc.errors import SolverNotFound
from wbc.internal_forces import internal_force_rows
from wbc.solvers import available_solvers
from wbc.tasks import ContactForceTask, Task

SEEDS = range(8)
BACKENDS = ("proxsuite", "daqp-native", "daqp", "osqp", "quadprog", "clarabel", "proxqp")


class Joints(Task):
    """A joint-space task on named joints (a user task, so the analytic controller stacks it)."""

    def __init__(self, robot, names, **kw):
        self.iv = np.array([robot.n_base + robot.joint_names.index(n) for n in names])
        self.iq = self.iv + (robot.nq - robot.nv)
        self._J = np.zeros((len(names), robot.nv))
        self._J[np.arange(len(names)), self.iv] = 1.0
        super().__init__(len(names), **kw)
        self.ref_pos = np.zeros(len(names))

    def jacobian(self, robot):
        return self._J

    def drift(self, robot):
        return np.zeros(self.dim)

    def error(self, robot):
        return self.ref_pos - robot.q[self.iq], -robot.v[self.iv]


def _state(robot, seed, support="double", *, full=True, mu=0.7, mu_torsion=0.05, scale=1.0):
    """Set ``robot`` at a seeded state; return (contacts, tasks).

    full: a task set that determines q̈ completely (CoM, base orientation, the upper-body
    joints, and in single support the swing foot's pose); otherwise no joint task.
    """
    rng = np.random.default_rng(seed)
    q = robot.q_nominal.copy()
    q[7:] += scale * 0.02 * rng.standard_normal(robot.na)
    v = scale * 0.02 * rng.standard_normal(robot.nv)
    robot.update(q, v)
    lx, ly = robot.sole_size
    sides = ("left", "right") if support == "double" else ("left",)
    contacts = [wbc.PlaneContact(robot.foot(s), lx, ly, mu=mu, mu_torsion=mu_torsion) for s in sides]
    for c in contacts:
        c.anchor(robot)
    com = wbc.ComTask(kp=50.0)
    com.set_reference(robot.com + scale * 0.005 * rng.standard_normal(3))
    base = wbc.FrameTask(robot.base_frame, "orientation", kp=50.0)
    R = robot.placement(robot.base_frame).rotation
    base.set_reference(R @ pin.exp3(scale * 0.01 * rng.standard_normal(3)))
    tasks = [com, base]
    if full:
        upper = [n for n in robot.joint_names if not n.startswith("leg")]
        joints = Joints(robot, upper, kp=50.0)
        joints.ref_pos = robot.q[joints.iq] + scale * 0.02 * rng.standard_normal(len(upper))
        tasks.append(joints)
    if support == "single":
        swing = wbc.FrameTask(robot.foot("right"), "pose", kp=50.0)
        M = robot.placement(robot.foot("right"))
        M.translation = M.translation + np.array([0.0, 0.0, 0.01]) + scale * 0.005 * rng.standard_normal(3)
        swing.set_reference(M)
        tasks.append(swing)
    return contacts, tasks


def _stacked_J(robot, contacts):
    return np.vstack([c.terms(robot).J for c in contacts])


def _dynamics_residual(robot, contacts, cmd) -> float:
    f = np.concatenate(cmd.wrenches)
    res = robot.A @ cmd.qdd + robot.nle - robot.S.T @ cmd.tau - _stacked_J(robot, contacts).T @ f
    return float(np.max(np.abs(res)))


def _rel(a, b) -> float:
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-12))


def _inactive_cases(talos, support, full, n_min=4, **kw):
    """Seeds at which neither the QP nor the analytic controller meets an inequality."""
    out = []
    for seed in SEEDS:
        contacts, tasks = _state(talos, seed, support, full=full)
        qp = QpController(**kw).compute(talos, contacts, tasks)
        an = AnalyticController().compute(talos, contacts, tasks)
        if qp.status == "ok" and qp.info["active_rows"] == 0 and an.status == "ok":
            out.append((seed, contacts, tasks, qp, an))
    assert len(out) >= n_min, f"only {len(out)} states with no active inequality"
    return out


# --------------------------------------------------------------------------- the analytic controller
@pytest.mark.parametrize("support", ("double", "single"))
def test_no_inequality_active_torques_equal_the_analytic_controllers(talos, support, record_property):
    worst = 0.0
    for seed, contacts, tasks, qp, an in _inactive_cases(talos, support, full=True):
        talos.update(talos.q, talos.v)  # (the helper left the robot at the last seed's state)
        contacts, tasks = _state(talos, seed, support, full=True)
        qp = QpController().compute(talos, contacts, tasks)
        an = AnalyticController().compute(talos, contacts, tasks)
        err = _rel(qp.tau, an.tau)
        worst = max(worst, err)
        assert err < 1e-2, f"seed {seed}: τ differs by {err:.2%}"
    record_property("tau_rel_err_max", worst)
    print(f"{support}: max relative torque difference QP vs analytic {worst:.2e}")


@pytest.mark.parametrize("support", ("double", "single"))
def test_no_inequality_active_closed_form(talos, support, record_property):
    """Independent of the analytic controller: the tasks (which determine q̈) are met, and the
    QP's wrenches are the contact-consistent wrenches (9) of its own torque."""
    worst_task = worst_f = 0.0
    for seed in SEEDS:
        contacts, tasks = _state(talos, seed, support, full=True)
        cmd = QpController().compute(talos, contacts, tasks)
        if cmd.info["active_rows"]:
            continue
        for t in tasks:
            tt = t.terms(talos)
            worst_task = max(worst_task, float(np.max(np.abs(tt.J @ cmd.qdd + tt.drift - tt.f_star))))
        cd = contact_dynamics(talos, contacts)
        f9 = cd.wrenches(talos.S.T @ cmd.tau)
        worst_f = max(worst_f, float(np.max(np.abs(f9 - np.concatenate(cmd.wrenches)))))
        np.testing.assert_allclose(cmd.qdd, cd.qdd(talos.S.T @ cmd.tau), atol=1e-5)
    assert worst_task < 2e-3  # [m/s², rad/s²]: the regularisers' bias (weights 1e-7 vs 1)
    assert worst_f < 1e-5  # [N, N·m]
    record_property("task_acc_err_max", worst_task)
    record_property("wrench_vs_eq9_max", worst_f)


@pytest.mark.parametrize("support", ("double", "single"))
def test_hierarchy_reproduces_the_acceleration_energy_minimiser(talos, support, record_property):
    """Tasks that leave q̈ free (no joint task): the analytic torque minimises the acceleration
    energy; the hierarchy keeps the tasks exactly and then minimises the same energy."""
    worst = 0.0
    for seed, contacts, tasks, _, an in _inactive_cases(talos, support, full=False, n_min=3, hierarchy=True):
        contacts, tasks = _state(talos, seed, support, full=False)
        an = AnalyticController().compute(talos, contacts, tasks)
        qp = QpController(hierarchy=True, solver="daqp-native").compute(talos, contacts, tasks)
        err = _rel(qp.tau, an.tau)
        worst = max(worst, err)
        assert err < 1e-2
    record_property("tau_rel_err_max", worst)


def test_the_paper_energy_differs_from_the_plain_one_without_a_com_task(talos):
    """Without a CoM task, q̈ᵀAq̈ and the paper's energy (with its 2 nleᵀq̈ term) pick different
    null-space motions; only the paper's matches the analytic controller."""
    _state(talos, 0, "double", full=False)
    lx, ly = talos.sole_size
    contacts = [wbc.PlaneContact(talos.foot(s), lx, ly, mu_torsion=0.05) for s in ("left", "right")]
    for c in contacts:
        c.anchor(talos)
    base = wbc.FrameTask(talos.base_frame, "pose", kp=50.0)
    base.set_reference(talos.placement(talos.base_frame))
    an = AnalyticController().compute(talos, contacts, [base])
    paper = QpController(hierarchy=True, solver="daqp-native").compute(talos, contacts, [base])
    plain = QpController(hierarchy=True, solver="daqp-native", energy="plain").compute(talos, contacts, [base])
    assert an.status == "ok" and paper.info["active_rows"] == 0
    assert _rel(paper.tau, an.tau) < 1e-2
    assert _rel(plain.tau, an.tau) > 5 * _rel(paper.tau, an.tau)


def test_internal_force_blocks_equal_the_shared_rows(talos):
    contacts, _ = _state(talos, 3, "double")
    qp = QpController(acceleration_energy=0.0, internal_weight=1.0, tie_break_weight=0.0, equality_penalty=0.0)
    qp.compute(talos, contacts, [])
    lay = next(iter(qp._layouts.values()))
    C = internal_force_rows(talos, contacts)
    np.testing.assert_allclose(lay.H[talos.nv :, talos.nv :], C.T @ C, atol=1e-12)


def test_internal_forces_zero_the_moments_perpendicular_to_the_feet_axis(talos):
    n = 0
    for seed in SEEDS:
        contacts, tasks = _state(talos, seed, "double")
        cmd = QpController().compute(talos, contacts, tasks)
        if cmd.info["active_rows"]:
            continue
        n += 1
        C = internal_force_rows(talos, contacts)
        assert float(np.max(np.abs(C @ np.concatenate(cmd.wrenches)))) < 1e-3  # [N·m]
    assert n >= 3


# --------------------------------------------------------------------------- inequalities
def _hard_request(talos, seed, support="double", mu=0.3):
    """A state whose tasks ask more than the contacts allow (large CoM acceleration, low μ)."""
    contacts, tasks = _state(talos, seed, support, full=False, mu=mu, mu_torsion=0.01, scale=4.0)
    tasks[0].set_reference(talos.com + np.array([0.04, 0.06, -0.02]))  # kp 50: 2-3 m/s²
    post = wbc.PostureTask(talos)
    return contacts, [*tasks, post]


def _assert_conditions(contacts, cmd, tol):
    for c, w in zip(contacts, cmd.wrenches, strict=True):
        m = c.margins(w)
        assert min(m.values()) > -tol, (c.name, m)


@pytest.mark.parametrize("support", ("double", "single"))
@pytest.mark.parametrize("solver", ("proxsuite", "daqp-native"))
def test_active_inequalities_hold_and_the_dynamics_too(talos, support, solver, record_property):
    n_active = 0
    for seed in SEEDS:
        contacts, tasks = _hard_request(talos, seed, support)
        cmd = QpController(solver=solver).compute(talos, contacts, tasks)
        assert cmd.status == "ok", cmd.info
        n_active += cmd.info["active_rows"]
        _assert_conditions(contacts, cmd, tol=1e-5)  # [N, N·m]
        assert _dynamics_residual(talos, contacts, cmd) < 1e-6
        assert np.all(np.abs(cmd.tau) <= talos.tau_max + 1e-6)
    assert n_active > len(SEEDS)  # the requests do meet the conditions
    record_property("active_rows", n_active)


def test_contact_wrench_cone_rows_hold(talos):
    for seed in range(4):
        contacts, tasks = _hard_request(talos, seed)
        cmd = QpController(cone="cwc").compute(talos, contacts, tasks)
        assert cmd.status == "ok"
        for c, w in zip(contacts, cmd.wrenches, strict=True):
            assert float(np.max(c.wrench_cone() @ w)) < 1e-6
            assert w[2] >= -1e-6
        assert _dynamics_residual(talos, contacts, cmd) < 1e-6


def test_more_facets_allow_more_tangential_force(talos):
    contacts, tasks = _hard_request(talos, 0)
    f4 = QpController().compute(talos, contacts, tasks).wrenches
    lx, ly = talos.sole_size
    contacts16 = [wbc.PlaneContact(c.frame, lx, ly, mu=c.mu, mu_torsion=c.mu_torsion, n_facets=16) for c in contacts]
    for c in contacts16:
        c.anchor(talos)
    f16 = QpController().compute(talos, contacts16, tasks).wrenches
    ratio4 = max(math.hypot(*w[:2]) / w[2] for w in f4)
    ratio16 = max(math.hypot(*w[:2]) / w[2] for w in f16)
    assert ratio4 <= 0.3 * math.cos(math.pi / 4) / math.cos(math.pi / 4) + 1e-6  # inside the cone
    assert ratio4 < ratio16 <= 0.3 + 1e-6


def test_ramped_fmax_bounds_the_normal_force(talos):
    contacts, tasks = _state(talos, 0, "double")
    right = contacts[1]
    right.ramp, right.ramp_force = 0.1, 1000.0  # breaking: f_z <= 100 N
    cmd = QpController().compute(talos, contacts, tasks)
    assert cmd.ok and cmd.wrenches[1][2] <= 100.0 + 1e-6 and cmd.wrenches[0][2] > 700.0
    right.ramp = 0.0
    cmd = QpController().compute(talos, contacts, tasks)
    assert cmd.ok and abs(cmd.wrenches[1][2]) < 1e-6
    assert _dynamics_residual(talos, contacts, cmd) < 1e-6


def test_fmin_bounds_the_normal_force(talos):
    contacts, tasks = _state(talos, 0, "double")
    contacts[1].f_min = 600.0
    cmd = QpController().compute(talos, contacts, tasks)
    assert cmd.ok and cmd.wrenches[1][2] >= 600.0 - 1e-6


def test_torque_limits_hold(talos):
    robot = wbc.load_robot("talos")
    contacts, tasks = _hard_request(robot, 2)
    free = QpController(torque_limits=False).compute(robot, contacts, tasks)
    robot.tau_max = np.minimum(robot.tau_max, 0.6 * np.abs(free.tau) + 0.5)
    cmd = QpController().compute(robot, contacts, tasks)
    assert cmd.ok and cmd.info["active_rows"] > 0
    assert np.all(np.abs(cmd.tau) <= robot.tau_max + 1e-6)
    assert _dynamics_residual(robot, contacts, cmd) < 1e-6


def test_joint_limits_as_acceleration_bounds(talos):
    robot = wbc.load_robot("talos")
    contacts, _ = _state(robot, 0, "double")
    j = robot.joint_names.index("arm_left_4_joint")
    q, v = robot.q.copy(), robot.v.copy()
    q[robot.nq - robot.na + j] = robot.q_max[j] - 0.01
    v[robot.n_base + j] = 0.5  # toward the limit
    robot.update(q, v)
    for c in contacts:
        c.anchor(robot)
    joints = Joints(robot, ["arm_left_4_joint"], kp=400.0)
    joints.ref_pos = np.array([robot.q_max[j] + 0.5])  # past the limit
    T = 0.05
    cmd = QpController(joint_limits=True, joint_limit_horizon=T).compute(robot, contacts, [joints])
    hi = 2 * (robot.q_max[j] - q[robot.nq - robot.na + j] - v[robot.n_base + j] * T) / T**2
    assert cmd.ok and cmd.qdd[robot.n_base + j] <= hi + 1e-6 and hi < 0
    free = QpController().compute(robot, contacts, [joints])
    assert free.qdd[robot.n_base + j] > 0


# --------------------------------------------------------------------------- back-ends
@pytest.mark.parametrize("solver", BACKENDS)
def test_every_backend_agrees_with_the_reference_solve(talos, solver, record_property):
    if solver not in available_solvers():
        pytest.skip(f"{solver} not installed")
    worst_f = worst_t = 0.0
    for seed in range(3):
        for make in (lambda s: _state(talos, s, "double"), lambda s: _hard_request(talos, s, "double"),
                     lambda s: _hard_request(talos, s, "single", mu=0.7)):
            contacts, tasks = make(seed)
            ref = QpController(solver="quadprog").compute(talos, contacts, tasks)
            cmd = QpController(solver=solver).compute(talos, contacts, tasks)
            assert ref.status == "ok" and cmd.status == "ok", (cmd.status, cmd.info)
            worst_f = max(worst_f, float(np.max(np.abs(np.concatenate(cmd.wrenches) - np.concatenate(ref.wrenches)))))
            worst_t = max(worst_t, float(np.max(np.abs(cmd.tau - ref.tau))))
    record_property("force_dev_max_N", worst_f)
    record_property("torque_dev_max_Nm", worst_t)
    print(f"{solver}: max force deviation {worst_f:.2e} N, torque {worst_t:.2e} N·m")
    assert worst_f < 1.0 and worst_t < 0.1


def test_exact_backends_agree_with_each_other(talos):
    for seed in range(3):
        contacts, tasks = _hard_request(talos, seed)
        a = QpController(solver="quadprog").compute(talos, contacts, tasks)
        b = QpController(solver="daqp-native").compute(talos, contacts, tasks)
        assert np.max(np.abs(np.concatenate(a.wrenches) - np.concatenate(b.wrenches))) < 1e-5
        assert np.max(np.abs(a.tau - b.tau)) < 1e-6


def _warm_sequence_deviation(talos, n_steps=300, **kw) -> float:
    """Largest force deviation of a warm-started proxsuite from the exact solve (DAQP) over a
    smooth sequence of states (the way a control loop uses it)."""
    contacts, tasks = _state(talos, 0, "double")
    q0, v0 = talos.q.copy(), talos.v.copy()
    settings = kw.pop("settings")
    qp = QpController(solver="proxsuite", settings=settings, **kw)
    ref = QpController(solver="daqp-native", **kw)
    dev = 0.0
    for i in range(n_steps):
        talos.update(q0 + np.r_[np.zeros(7), 0.02 * np.sin(0.02 * i + np.arange(talos.na))],
                     v0 + 0.1 * np.cos(0.02 * i + np.arange(talos.nv)))
        a, b = qp.compute(talos, contacts, tasks), ref.compute(talos, contacts, tasks)
        assert a.ok and b.ok
        dev = max(dev, float(np.max(np.abs(np.concatenate(a.wrenches) - np.concatenate(b.wrenches)))))
    return dev


def test_a_loose_tolerance_moves_the_weakly_determined_internal_force(talos, record_property):
    """With a plain ε‖τ‖² tie-break (ε = 1e-8) the internal forces' curvature is ε × a squared
    lever arm: a loose (1e-3), warm-started solve leaves them newtons off (measured 6-47 N,
    depending on the state sequence and options), the default tolerance within 1 N. The
    projected tie-break (the default) determines them better: ~1e-4 N at the default."""
    weak = {"tie_break_weight": 0.0, "torque_weight": 1e-8}
    devs = {
        "weak_default": _warm_sequence_deviation(talos, settings="default", **weak),
        "weak_loose": _warm_sequence_deviation(talos, settings="loose", **weak),
        "projected_default": _warm_sequence_deviation(talos, settings="default"),
        "projected_loose": _warm_sequence_deviation(talos, settings="loose"),
    }
    record_property("force_dev_N", devs)
    print(f"warm proxsuite vs exact, max force deviation [N]: {devs}")
    assert devs["weak_loose"] > 1.0 > devs["weak_default"]
    assert devs["projected_default"] < 1e-2
    assert devs["projected_loose"] > devs["projected_default"]


def test_one_solver_object_per_contact_set(talos):
    qp = QpController(solver="proxsuite")
    contacts, tasks = _state(talos, 0, "double")
    for _ in range(3):
        assert qp.compute(talos, contacts, tasks).ok
    backend = qp._solvers[0]
    assert backend.created == 1
    single, tasks1 = _state(talos, 0, "single")
    assert qp.compute(talos, single, tasks1).ok and backend.created == 2
    contacts, tasks = _state(talos, 1, "double")
    assert qp.compute(talos, contacts, tasks).ok and backend.created == 2  # cached, warm


def test_full_formulation_gives_the_same_solution(talos):
    for seed in range(3):
        contacts, tasks = _hard_request(talos, seed)
        a = QpController(solver="daqp-native").compute(talos, contacts, tasks)
        b = QpController(solver="daqp-native", formulation="full").compute(talos, contacts, tasks)
        assert b.ok
        assert np.max(np.abs(a.tau - b.tau)) < 1e-4
        assert np.max(np.abs(np.concatenate(a.wrenches) - np.concatenate(b.wrenches))) < 1e-3


# --------------------------------------------------------------------------- failures are data
def test_an_fmin_the_robot_cannot_bear_is_infeasible(talos):
    contacts, tasks = _state(talos, 0, "double")
    qp = QpController()
    good = qp.compute(talos, contacts, tasks)
    assert good.ok and qp.failures == 0
    for c in contacts:
        c.f_min = 3000.0  # 6000 N up through legs limited to 100-300 N·m
    bad = qp.compute(talos, contacts, tasks)
    assert bad.status in ("infeasible", "failed") and not bad.ok
    assert qp.failures == 1 and bad.info["failures"] == 1
    assert np.all(np.isfinite(bad.tau)) and bad.info["fallback"] == "hold"
    np.testing.assert_allclose(bad.tau, good.tau)
    fresh = QpController(hold_steps=0)
    cmd = fresh.compute(talos, contacts, tasks)
    assert not cmd.ok and cmd.info["fallback"] == "gravity"
    assert np.all(np.isfinite(cmd.tau)) and np.all(np.abs(cmd.tau) <= talos.tau_max)


def test_a_hard_com_target_off_the_support_is_infeasible(talos):
    contacts, tasks = _state(talos, 0, "double")
    com = tasks[0]
    com.set_reference(talos.com + np.array([0.0, 1.0, 0.0]))  # 1 m sideways, kp 50: 50 m/s²
    soft = QpController().compute(talos, contacts, tasks)
    assert soft.status == "ok"  # weighted: the best compromise
    for solver in ("daqp-native", "proxsuite"):
        qp = QpController(solver=solver, hard_tasks=("com",), settings={"max_iter": 300})
        cmd = qp.compute(talos, contacts, tasks)
        assert cmd.status in ("infeasible", "failed") and qp.failures == 1
        assert np.all(np.isfinite(cmd.tau))


def test_hard_tasks_are_met_exactly_when_feasible(talos):
    contacts, tasks = _state(talos, 2, "double")
    cmd = QpController(hard_tasks=("com",)).compute(talos, contacts, tasks)
    tt = tasks[0].terms(talos)
    assert cmd.ok and np.max(np.abs(tt.J @ cmd.qdd + tt.drift - tt.f_star)) < 1e-6


class _Broken(Task):
    """Valid when the controller first checks it, singular from the next evaluation on."""

    def __init__(self):
        super().__init__(3, name="broken")
        self.calls = 0

    def jacobian(self, robot):
        self.calls += 1
        if self.calls == 1:
            return np.zeros((3, robot.nv))
        raise FloatingPointError("singular")

    def drift(self, robot):
        return np.zeros(3)

    def error(self, robot):
        return np.zeros(3), np.zeros(3)


def test_compute_never_raises(talos):
    contacts, tasks = _state(talos, 0, "double")
    qp = QpController()
    cmd = qp.compute(talos, contacts, [*tasks, _Broken()])
    assert cmd.status == "failed" and "singular" in cmd.info["error"] and qp.failures == 1
    assert np.all(np.isfinite(cmd.tau))
    tasks[0].ref_pos = np.full(3, np.nan)
    cmd = qp.compute(talos, contacts, tasks)
    assert cmd.status in STATUSES and not cmd.ok and np.all(np.isfinite(cmd.tau))


# --------------------------------------------------------------------------- hierarchy, force tasks
def test_hierarchy_keeps_the_higher_level_whatever_the_lower_weight(talos):
    contacts, _ = _state(talos, 0, "double")
    com = wbc.ComTask(kp=100.0, priority=0)
    com.set_reference(talos.com + np.array([0.0, 0.02, -0.03]))
    post = wbc.PostureTask(talos, weight=10.0, priority=1)  # heavy, and pulls the CoM back
    post.set_reference(talos.q[7:])
    tt = com.terms(talos)

    def com_err(cmd):
        return float(np.max(np.abs(tt.J @ cmd.qdd + tt.drift - tt.f_star)))

    alone = QpController(hierarchy=True).compute(talos, contacts, [com])
    strict = QpController(hierarchy=True).compute(talos, contacts, [com, post])
    weighted = QpController().compute(talos, contacts, [com, post])
    assert strict.status == "ok" and strict.info["levels"] == 3
    assert com_err(strict) < com_err(alone) + 1e-5
    assert com_err(weighted) > 100 * max(com_err(strict), 1e-6)
    # the lower level still acts where the upper leaves room
    pe = post.terms(talos)
    r = lambda c: np.linalg.norm(pe.J @ c.qdd + pe.drift - pe.f_star)  # noqa: E731
    assert r(strict) < r(alone)


def test_contact_force_task_reaches_its_target(talos):
    contacts, tasks = _state(talos, 0, "double")
    ft = ContactForceTask(contacts[0], components=[2], weight=1e-2)
    ft.set_reference(np.r_[0, 0, 300.0, 0, 0, 0])
    cmd = QpController().compute(talos, contacts, [*tasks, ft])
    assert cmd.ok and abs(cmd.wrenches[0][2] - 300.0) < 1.0


def test_split_reference_shares_the_weight_without_sagging(talos):
    contacts, tasks = _state(talos, 0, "double", full=False)
    lx, ly = talos.sole_size
    tasks[0].set_reference(talos.com)  # hold the CoM where it is
    qp = QpController(internal_forces=False, force_reference="split")
    cmd = qp.compute(talos, contacts, tasks)
    assert cmd.ok
    ref = reference_split(talos, contacts)
    fz = [w[2] for w in cmd.wrenches]
    assert abs(sum(fz) - talos.mass * 9.81) < 0.05 * talos.mass * 9.81  # no sag
    np.testing.assert_allclose(fz, [ref[2], ref[8]], atol=30.0)
    tt = tasks[0].terms(talos)
    assert np.max(np.abs(tt.J @ cmd.qdd + tt.drift - tt.f_star)) < 1e-2


# --------------------------------------------------------------------------- API
def test_registry_and_command_fields(talos):
    qp = make_controller("qp", solver="daqp-native")
    assert isinstance(qp, QpController)
    contacts, tasks = _state(talos, 0, "double")
    cmd = qp.compute(talos, contacts, tasks)
    assert cmd.tau.shape == (talos.na,) and cmd.qdd.shape == (talos.nv,)
    assert [w.shape for w in cmd.wrenches] == [(6,), (6,)]
    assert set(cmd.timings) >= {"build", "solve"} and all(v >= 0 for v in cmd.timings.values())
    assert {"iterations", "solver", "active_rows", "failures"} <= set(cmd.info)
    f = np.concatenate(cmd.wrenches)
    np.testing.assert_allclose(np.concatenate(split(contacts, f)), f)


def test_unknown_solver_fails_at_construction():
    with pytest.raises(SolverNotFound, match="pip install"):
        QpController(solver="cplexx")


@pytest.mark.parametrize("kw", ({"formulation": "dense"}, {"cone": "circle"}, {"energy": "kinetic"},
                                {"acceleration_energy": -1.0}, {"force_reference": "zero"}, {"hold_steps": -1},
                                {"joint_limit_horizon": 0.0}))
def test_bad_options_fail_at_construction(kw):
    with pytest.raises(wbc.WbcError):
        QpController(**kw)


@pytest.mark.parametrize("formulation", ("reduced", "full"))
def test_closed_form_free_internal_forces_span_the_svd_null_space(talos, formulation):
    """Two soles: the squeeze and twist of the closed form span null([Jc,bᵀ; C_int]), so the
    tie-break is the same as with the generic SVD basis: the same objective, term for term."""
    contacts, tasks = _state(talos, 4, "double")
    qp = QpController(formulation=formulation)
    cmd = qp.compute(talos, contacts, tasks)
    lay = qp.layout
    assert lay.two_planes
    N2 = lay.N2.copy()
    H, g = lay.H.copy(), lay.g.copy()
    lay.two_planes = False  # the SVD path on the same layout (it fills [Jc,bᵀ; C_int])
    generic = qp.compute(talos, contacts, tasks)
    assert np.max(np.abs(lay.H - H)) <= 1e-9 * np.max(np.abs(H))
    assert np.max(np.abs(lay.g - g)) <= 1e-9 * np.max(np.abs(g))
    M = lay.M_stack
    assert np.max(np.abs(M @ N2)) < 1e-12
    _, sv, Vt = np.linalg.svd(M)
    null = Vt[int(np.count_nonzero(sv > 1e-9 * sv[0])) :].T
    assert null.shape[1] == 2
    np.testing.assert_allclose(null @ (null.T @ N2), N2, atol=1e-10)
    np.testing.assert_allclose(N2.T @ N2, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(generic.tau, cmd.tau, atol=1e-6)


def test_no_contact_is_free_fall_of_the_base(talos):
    """Flight: the base rows alone; the base's acceleration is the unactuated one."""
    _state(talos, 0, "double")
    post = wbc.PostureTask(talos)
    cmd = QpController().compute(talos, [], [post])
    assert cmd.ok and cmd.wrenches == []
    res = talos.A @ cmd.qdd + talos.nle - talos.S.T @ cmd.tau
    assert np.max(np.abs(res)) < 1e-6
    assert abs(cmd.qdd[2] + 9.81) < 0.5  # the base falls


def test_a_contact_out_of_the_internal_force_choice(talos):
    """A contact with ``internal_force_choice = False`` takes no part in C_int (as in
    ``internal_force_rows``): the QP's moment blocks are the shared rows' CᵀC."""
    contacts, _ = _state(talos, 3, "double")
    hand = wbc.PointContact(talos.hand("left"))
    hand.anchor(talos)
    for out in (contacts[1], hand):
        cs = [*contacts, hand] if out is hand else contacts
        out.internal_force_choice = False
        qp = QpController(acceleration_energy=0.0, internal_weight=1.0, tie_break_weight=0.0, equality_penalty=0.0)
        qp.compute(talos, cs, [])
        C = internal_force_rows(talos, cs)
        nv = talos.nv
        np.testing.assert_allclose(qp.layout.H[nv:, nv:], C.T @ C, atol=1e-12)
        out.internal_force_choice = True


def test_auto_formulation_picks_the_eliminated_form_where_it_suits(talos):
    """'auto' (the default): eliminated, but the equalities kept for OSQP and a hierarchy."""
    contacts, tasks = _state(talos, 1, "double")
    for kw, form in (({}, "eliminated"), ({"solver": "proxsuite"}, "eliminated"), ({"solver": "osqp"}, "reduced"),
                     ({"hierarchy": True}, "reduced"), ({"formulation": "eliminated", "hierarchy": True}, "reduced"),
                     ({"formulation": "reduced"}, "reduced"), ({"formulation": "full"}, "full")):
        if kw.get("solver", "daqp-native") not in available_solvers():
            continue
        ctrl = QpController(**kw)
        assert ctrl.form == form, kw
        assert ctrl.compute(talos, contacts, tasks).ok
        assert (ctrl.layout.elim is not None) == (form == "eliminated"), kw


@pytest.mark.parametrize("compiled", (True, False), ids=("compiled", "numpy"))
@pytest.mark.parametrize("support", ("double", "single"))
def test_eliminated_and_equality_forms_give_the_same_command(talos, support, compiled):
    """The default eliminated problem (x = x0 + Z z, inequalities only), built compiled or
    with numpy, against the same QP with the equalities kept, on seeded states with and
    without active contact rows."""
    worst = 0.0
    for seed in range(3):
        for make in (lambda s: _state(talos, s, support), lambda s: _hard_request(talos, s, support, mu=0.5)):
            contacts, tasks = make(seed)
            kept = QpController(formulation="reduced", solver="quadprog").compute(talos, contacts, tasks)
            ctrl = QpController(formulation="eliminated", compiled=compiled)
            elim = ctrl.compute(talos, contacts, tasks)
            assert ctrl.layout.elim is not None
            assert (ctrl.layout.kernel is not None) if compiled else ctrl.layout.elim.picks >= 1
            assert kept.ok and elim.ok, (kept.info, elim.info)
            worst = max(worst, float(np.max(np.abs(elim.tau - kept.tau))),
                        float(np.max(np.abs(np.concatenate(elim.wrenches) - np.concatenate(kept.wrenches)))))
            assert _dynamics_residual(talos, contacts, elim) < 1e-6
    print(f"{support}: eliminated vs equalities kept, max |Δτ|, |Δf| = {worst:.2e}")
    assert worst < 1e-4
