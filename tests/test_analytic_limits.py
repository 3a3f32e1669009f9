"""The analytic controller at its torque limits (step 6) and on near-singular mass matrices.

References independent of ``wbc.dynamics``: the achieved accelerations and contact wrenches come
from pinocchio's KKT contact solver (``test_analytic._pin_dynamics``), the task accelerations from
pinocchio's forward kinematics (``_achieved``), the plain clip from the controller run with the
limits lifted and ``np.clip`` here, the rotor-inertia floor from pinocchio's own armature
(``model.armature``) in ``pin.forwardDynamics``.

States: ``test_analytic._state`` (nominal posture + U(±0.1) rad joint offsets, v ~ 0.1 N(0, 1)),
seeded, with its CoM + torso (+ swing foot) tasks. Measured numbers are printed and recorded as
pytest user properties.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import LinAlgError
from test_analytic import _achieved, _check_conditions, _feet, _pin_dynamics, _report, _state, _tasks

import wbc
from wbc.contacts import split
from wbc.controllers import make_controller
from wbc.controllers.analytic import AnalyticController
from wbc.linalg import INERTIA_FLOOR_RTOL, chol, inertia_chol
from wbc.sim.model_world import ModelWorld

ROBOTS = ("talos", "g1")
SEEDS = (0, 1, 2)


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request) -> wbc.RobotModel:
    return wbc.load_robot(request.param)


def _case(r: wbc.RobotModel, support: str, seed: int):
    q, v = _state(r, seed)
    r.update(q, v)
    if support == "double":
        return q, v, _feet(r), _tasks(r, seed)
    return q, v, _feet(r, ("left",)), _tasks(r, seed, swing="right")


def _errors(r, contacts, tasks, q, v, tau) -> tuple[float, float]:
    """(the contact conditions' largest violation max(C f − d), max |ẍ − f*| over the tasks), from
    pinocchio's contact dynamics at tau."""
    qdd, f = _pin_dynamics(r, contacts, q, v, tau)
    r.update(q, v)
    viol = max(float(np.max(c.inequalities()[0] @ w - c.inequalities()[1])) for c, w in
               zip(contacts, split(contacts, f), strict=True))
    err = max(float(np.max(np.abs(_achieved(r, t, q, v, qdd) - t.desired_acceleration(r)))) for t in tasks)
    return viol, err


def _limits(r, tau_free: np.ndarray, bind: int, fraction: float) -> np.ndarray:
    """Limits at which exactly the ``bind`` joints of largest |τ| bind, at ``fraction`` of their
    unlimited torque; every other joint's limit 1.5 times its unlimited torque (or its own)."""
    tmax = np.maximum(r.tau_max, 1.5 * np.abs(tau_free))
    j = np.argsort(-np.abs(tau_free))[:bind]
    tmax[j] = fraction * np.abs(tau_free[j])
    return tmax


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("support", ["double", "single"])
def test_binding_limits_are_met_and_cost_less_than_the_clip(robot, support, seed, record_property):
    """Two joints' limits at 80 % of their unlimited torque: no limit exceeded, the contact conditions
    met, the reported task error the measured one, at least one joint at its limit (the other may be
    released), and the tasks missed less than by the clip: in
    single support met (the re-solve kept); in double support at most as much as by the clip (a fixed
    leg joint can leave the re-solve without the internal-force freedom it needs, see the module
    docstring of wbc.controllers.analytic: the clip followed by the clamp is then kept)."""
    r = robot
    real = r.tau_max.copy()
    q, v, contacts, tasks = _case(r, support, seed)
    try:
        r.tau_max = np.full(r.na, np.inf)
        tau_free = AnalyticController().compute(r, contacts, tasks).tau
        r.tau_max = _limits(r, tau_free, 2, 0.8)
        r.update(q, v)
        cmd = AnalyticController().compute(r, contacts, tasks)
        tmax = r.tau_max.copy()
    finally:
        r.tau_max = real
    assert np.all(np.abs(cmd.tau) <= tmax)
    # >= 1, not 2: a joint fixed at its limit can be released when the re-solve no longer needs it
    # there (step 6's release; talos-double-1 keeps one joint at its limit)
    assert cmd.info["saturated"] >= 1
    viol, err = _errors(r, contacts, tasks, q, v, cmd.tau)
    clip_viol, clip_err = _errors(r, contacts, tasks, q, v, np.clip(tau_free, -tmax, tmax))
    name = f"[{r.name},{support},{seed}]"
    _report(record_property, f"task_acc_error{name}", err)
    _report(record_property, f"clip_task_acc_error{name}", clip_err)
    _report(record_property, f"saturated{name}", cmd.info["saturated"])
    _report(record_property, f"kept{name}", cmd.info["saturation_kept"])
    assert err == pytest.approx(cmd.info["task_acc_error"], abs=1e-7)
    assert viol <= 1e-6
    assert err <= clip_err * (1 + 1e-9)
    if cmd.info["saturation_kept"] == "re-solve":
        assert cmd.info["saturation_clipped"] == 0  # no last-safety clip was needed
    if support == "single":
        assert cmd.info["saturation_kept"] == "re-solve" and cmd.info["saturation_passes"] >= 1
        assert err < 1e-6 < clip_err
    _check_conditions(contacts, cmd.wrenches)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("support", ["double", "single"])
def test_never_worse_than_the_clip(robot, support, seed, record_property):
    """At the real limits and harder references (the tasks' f* ×20, so that many joints saturate),
    the command, in priority order (the contact conditions' violation, then the task error), is
    never worse than the plain clip of the unlimited torque."""
    r = robot
    real = r.tau_max.copy()
    q, v, contacts, tasks = _case(r, support, seed)
    for t in tasks:
        t.ref_acc = 20.0 * t.ref_acc
    try:
        r.tau_max = np.full(r.na, np.inf)
        tau_free = AnalyticController().compute(r, contacts, tasks).tau
    finally:
        r.tau_max = real
    r.update(q, v)
    cmd = AnalyticController().compute(r, contacts, tasks)
    assert np.all(np.abs(cmd.tau) <= real)
    viol, err = _errors(r, contacts, tasks, q, v, cmd.tau)
    clip_viol, clip_err = _errors(r, contacts, tasks, q, v, np.clip(tau_free, -real, real))
    name = f"[{r.name},{support},{seed}]"
    _report(record_property, f"violation,error{name}", (viol, err))
    _report(record_property, f"clip violation,error{name}", (clip_viol, clip_err))
    if np.any(np.abs(tau_free) > real):
        assert cmd.info["saturated"] >= 1
    tol = 1e-6
    if clip_viol > tol:  # the clip breaks the contact conditions: the command breaks them less
        assert viol <= clip_viol + tol
    if max(viol, clip_viol) <= tol or abs(viol - clip_viol) <= tol:
        assert err <= clip_err * (1 + 1e-6) + 1e-9


def test_without_binding_limits_step_6_changes_nothing(robot):
    """Limits above every torque: the torque is bit-identical to the one with no limits at all,
    the state of the old clip path (which then clipped nothing)."""
    r = robot
    real = r.tau_max.copy()
    for support in ("double", "single"):
        for seed in SEEDS:
            q, v, contacts, tasks = _case(r, support, seed)
            try:
                r.tau_max = np.full(r.na, np.inf)
                free = AnalyticController().compute(r, contacts, tasks)
                r.tau_max = 1.01 * np.abs(free.tau)
                r.update(q, v)
                cmd = AnalyticController().compute(r, contacts, tasks)
            finally:
                r.tau_max = real
            np.testing.assert_array_equal(cmd.tau, free.tau)
            np.testing.assert_array_equal(cmd.qdd, free.qdd)
            assert cmd.status == free.status and cmd.info["saturated"] == 0


@pytest.mark.parametrize("name, options", [("analytic", {"saturation_iterations": 0}), ("analytic_plain", {})])
def test_zero_passes_is_the_plain_clip(talos, name, options):
    """``saturation_iterations=0`` (analytic_plain's default) keeps the old path, the clip, bit for bit."""
    r = talos
    real = r.tau_max.copy()
    q, v, contacts, tasks = _case(r, "double", 0)
    try:
        r.tau_max = np.full(r.na, np.inf)
        tau_free = make_controller(name, **options).compute(r, contacts, tasks).tau
        r.tau_max = _limits(r, tau_free, 3, 0.5)
        r.update(q, v)
        cmd = make_controller(name, **options).compute(r, contacts, tasks)
        tmax = r.tau_max.copy()
    finally:
        r.tau_max = real
    np.testing.assert_array_equal(cmd.tau, np.clip(tau_free, -tmax, tmax))
    assert cmd.info["saturated"] == cmd.info["saturation_clipped"] == 3 and cmd.status == "degraded"


def test_joints_without_torque_are_left_out(talos, record_property):
    """Zero limits on both arms (as romeo's hands have): their torque is exactly 0 and the legs and
    torso meet the CoM and torso tasks alone, within the contact conditions."""
    r = talos
    real = r.tau_max.copy()
    arms = np.array(["arm" in n for n in r.joint_names])
    q, v, contacts, tasks = _case(r, "double", 1)
    try:
        r.tau_max = np.where(arms, 0.0, np.inf)
        cmd = AnalyticController().compute(r, contacts, tasks)
    finally:
        r.tau_max = real
    assert np.all(cmd.tau[arms] == 0.0) and cmd.info["saturated"] == arms.sum()
    viol, err = _errors(r, contacts, tasks, q, v, cmd.tau)
    _report(record_property, "task_acc_error[arms at 0]", err)
    assert err < 1e-6 and viol <= 1e-6


def test_g1_on_one_foot_at_its_real_limits(record_property):
    """G1 on its left foot at the nominal posture (v = 0, the tasks holding the current state), no
    reaction-force control: the 35 N·m ankle-roll limit binds (the CoM is 0.12 m beside the foot).
    The re-solve meets the tasks within the real limits; the clip, computed here, does not."""
    r = wbc.load_robot("g1")
    q, v = r.q_nominal.copy(), np.zeros(r.nv)
    r.update(q, v)
    contacts, tasks = _feet(r, ("left",)), _tasks(r, 0, swing="right")
    for t in tasks:
        t.ref_acc = np.zeros(t.dim)
    tasks[0].set_reference(r.com)
    real = r.tau_max.copy()
    try:
        r.tau_max = np.full(r.na, np.inf)
        tau_free = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks).tau
    finally:
        r.tau_max = real
    r.update(q, v)
    cmd = AnalyticController(reaction_force_control=False).compute(r, contacts, tasks)
    assert np.any(np.abs(tau_free) > real) and np.all(np.abs(cmd.tau) <= real)
    _, err = _errors(r, contacts, tasks, q, v, cmd.tau)
    _, clip_err = _errors(r, contacts, tasks, q, v, np.clip(tau_free, -real, real))
    _report(record_property, "task_acc_error[g1 one foot, re-solve, clip]", (err, clip_err))
    assert cmd.status == "ok" and cmd.info["saturation_kept"] == "re-solve" and cmd.info["saturated"] >= 1
    assert err < 1e-8 and clip_err > 1.0


@pytest.mark.parametrize("n", [-1, 1.5])
def test_bad_saturation_iterations_raise(n):
    with pytest.raises(wbc.ConfigError, match="saturation_iterations"):
        AnalyticController(saturation_iterations=n)


@pytest.mark.parametrize("value", [0.0, -1e-6, float("nan")])
def test_a_regularisation_that_leaves_the_clamp_singular_raises(value):
    """The clamp inverts Q = W + ε I (W singular where contacts leave internal forces): ε must be > 0."""
    with pytest.raises(wbc.ConfigError, match="regularisation must be > 0"):
        AnalyticController(regularisation=value)


# --------------------------------------------------------------------------- near-singular A
def _weak(name: str) -> wbc.RobotModel:
    """The robot with every leaf link (feet, hands, head: no child) of zero inertia and no
    armature: a joint with no inertia at all, as iCub's and romeo's models have."""
    r = wbc.load_robot(name)
    m = r.model.copy()
    for j in range(1, m.njoints):
        if all(m.parents[k] != j for k in range(1, m.njoints)):
            m.inertias[j] = pin.Inertia(1e-9, np.zeros(3), np.zeros((3, 3)))
    m.armature = np.zeros(m.nv)
    return wbc.RobotModel(m, r.profile, q_nominal=r.q_nominal)


def test_inertia_factor(robot):
    """A well-conditioned A is factorised as it is; a singular one with δ = INERTIA_FLOOR_RTOL ×
    its largest joint diagonal entry on the joint rows; a non-finite one gives a non-finite factor."""
    c, floor = inertia_chol(robot.A, robot.n_base)
    assert floor == 0.0
    np.testing.assert_array_equal(c[0], chol(robot.A)[0])
    weak = _weak(robot.name)
    A = weak.A
    try:  # not factorisable, or with a pivot of round-off
        d = np.diag(chol(A)[0]) ** 2
        assert d.min() < 1e-12 * d.max()
    except LinAlgError:
        pass
    c, floor = inertia_chol(A, weak.n_base)
    assert floor == INERTIA_FLOOR_RTOL * np.max(np.diag(A)[weak.n_base :])
    L = np.tril(c[0])
    np.testing.assert_allclose(L @ L.T, A + floor * np.diag(np.r_[np.zeros(weak.n_base), np.ones(weak.na)]),
                               atol=1e-12)
    bad = A.copy()
    bad[-1, -1] = np.nan
    assert not np.all(np.isfinite(inertia_chol(bad, weak.n_base)[0][0]))


@pytest.mark.parametrize("name", ROBOTS)
def test_both_controllers_finite_on_a_near_singular_model(name, record_property):
    """Leaf links of zero inertia: both controllers return finite torques with a success status;
    the analytic controller's expected q̈ is pinocchio's for the robot with the floor as armature,
    and its tasks are met in that model."""
    r = _weak(name)
    for support in ("double", "single"):
        for seed in SEEDS:
            q, v, contacts, tasks = _case(r, support, seed)
            for ctrl in ("analytic", "qp"):
                r.update(q, v)
                cmd = make_controller(ctrl).compute(r, contacts, [*tasks, wbc.PostureTask(r)])
                assert cmd.ok and np.all(np.isfinite(cmd.tau)), (ctrl, cmd.status, cmd.info)
                if ctrl != "analytic":
                    continue
                floor = cmd.info["inertia_floor"]
                assert floor > 0
                m = r.model.copy()
                m.armature = np.r_[np.zeros(r.n_base), np.full(r.na, floor)]
                twin = wbc.RobotModel(m, r.profile, q_nominal=r.q_nominal)
                qdd, _ = _pin_dynamics(twin, contacts, q, v, cmd.tau)
                np.testing.assert_allclose(cmd.qdd, qdd, atol=1e-6 * (1 + np.abs(qdd).max()))
                twin.update(q, v)
                err = max(float(np.max(np.abs(_achieved(twin, t, q, v, qdd) - t.desired_acceleration(twin))))
                          for t in tasks)
                _report(record_property, f"task_acc_error[{name} weak,{support},{seed}]", err)
                if cmd.info["saturated"] == 0:
                    assert err < 1e-6


@pytest.mark.parametrize("ctrl", ["analytic", "qp"])
@pytest.mark.parametrize("name", ROBOTS)
def test_near_singular_model_stands_for_a_second(name, ctrl, record_property):
    """The robot with zero-inertia leaf links stands 1 s in the model world (the same model, the
    same floor), pushed sideways on the torso with 10 % of its weight for 0.1 s at 0.2 s: finite,
    no failed step, the CoM moved by the push and back within 1 mm of where it started."""
    r, wr = _weak(name), _weak(name)
    world = ModelWorld(wr)
    world.schedule_push(0.2, r.profile.torso, [0.0, 0.1 * r.mass * 9.81, 0.0], 0.1)
    contacts = _feet(r)
    com = wbc.ComTask()
    com.set_reference(r.com.copy())
    torso = wbc.FrameTask(r.profile.torso, "orientation", kp=50.0)
    torso.set_reference(r.placement(r.profile.torso).rotation)
    tasks = [com, torso, wbc.PostureTask(r)]
    c0 = r.com.copy()
    controller = make_controller(ctrl)
    statuses = set()
    excursion = 0.0
    for _ in range(1000):
        _, q, v = world.state()
        r.update(q, v)
        excursion = max(excursion, float(np.linalg.norm(r.com - c0)))
        cmd = controller.compute(r, contacts, tasks)
        statuses.add(cmd.status)
        world.set_contacts(contacts)
        world.step(cmd.tau)
    _, q, v = world.state()
    r.update(q, v)
    drift = float(np.linalg.norm(r.com - c0))
    _report(record_property, f"com_excursion_m,com_drift_m[{name},{ctrl}]", (excursion, drift))
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
    assert statuses <= {"ok", "clamped", "degraded"} and controller.failures == 0, statuses
    assert excursion > 1e-3 and drift < 1e-3
