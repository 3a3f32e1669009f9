"""The controller contract, checked on every registered controller through the public API.

* Tasks mean the same to every controller: a user's joint-space task written from the Task
  protocol, equal to ``PostureTask`` (same rows, gains, weight, priority), gives the same
  torques as ``PostureTask``, in each controller and in each of its priority modes.
* ``Controller.compute`` validates each new task and contact once: a contact on a misspelled
  frame, a task whose Jacobian has the wrong width, a string where a task belongs raise a
  WbcError naming what is wrong, from every controller.
* A forced numerical failure gives the documented fallback of ``FallbackPolicy`` in every
  controller: the previous command held for ``hold_steps`` failures in a row, then
  ``gravity_command``.
* One reference type (``Reference``) and one ``set_reference(position, velocity,
  acceleration)`` for every task; ``ContactForceTask`` is a Task of role "force".
"""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import wbc
from wbc.controllers import make_controller
from wbc.controllers.analytic import AnalyticController
from wbc.controllers.base import FallbackPolicy, NumericalFailure, gravity_command
from wbc.tasks import POSTURE_PRIORITY, Reference

CONTROLLERS = ("analytic", "analytic_plain", "qp")


class JointTask(wbc.Task):
    """A user's joint-space task on every actuated joint [rad], from the protocol alone."""

    def __init__(self, robot, **kw):
        super().__init__(robot.na, **kw)
        self.na, self.nb = robot.na, robot.n_base
        self.J = robot.S.copy()
        self.ref_pos = robot.q_nominal[robot.nq - robot.na :].copy()
        self.ref_vel = np.zeros(robot.na)

    def jacobian(self, robot):
        return self.J

    def drift(self, robot):
        return np.zeros(self.na)

    def error(self, robot):
        return self.ref_pos - robot.q[-self.na :], self.ref_vel - robot.v[self.nb :]


def _state(robot, seed: int):
    rng = np.random.default_rng(500 + seed)
    q = robot.q_nominal.copy()
    q[robot.nq - robot.na :] += rng.uniform(-0.05, 0.05, robot.na)
    return q, 0.05 * rng.standard_normal(robot.nv), rng


def _feet(robot, sides=("left", "right")):
    lx, ly = robot.sole_size
    return [wbc.PlaneContact(robot.foot(s), lx, ly) for s in sides]


def _com(robot, rng):
    com = wbc.ComTask(kp=50.0)
    com.set_reference(robot.com + 0.005 * rng.standard_normal(3))
    return com


# --------------------------------------------------------------------------- tasks mean the same
@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("priority", [POSTURE_PRIORITY, 1])
@pytest.mark.parametrize("ctl", ["analytic", "analytic_plain", "qp", "qp_hierarchy"])
def test_user_joint_task_equals_posture_task(talos, ctl, priority, seed, record_property):
    """The same rows, gains, weight and priority give the same torques: no controller reads the
    task's type. Analytic: to the last bit (the same arithmetic); QP: to the solver's tolerance."""
    r = talos
    q, v, rng = _state(r, seed)
    r.update(q, v)
    contacts = _feet(r)
    offset = rng.uniform(-0.2, 0.2, r.na)
    posture = wbc.PostureTask(r, kp=10.0, weight=1e-3, priority=priority)
    posture.set_reference(posture.ref_pos + offset)
    user = JointTask(r, kp=10.0, weight=1e-3, priority=priority)
    user.set_reference(user.ref_pos + offset)
    np.testing.assert_array_equal(user.terms(r).f_star, posture.terms(r).f_star)
    name, opts = ("qp", {"hierarchy": True}) if ctl == "qp_hierarchy" else (ctl, {})
    taus = []
    for t in (posture, user):
        r.update(q, v)
        cmd = make_controller(name, **opts).compute(r, contacts, [_com(r, np.random.default_rng(seed)), t])
        assert cmd.ok, cmd.info
        taus.append(cmd.tau)
    diff = float(np.max(np.abs(taus[0] - taus[1])))
    record_property(f"joint_vs_posture[{ctl},{priority},{seed}]", diff)
    if ctl.startswith("analytic"):
        np.testing.assert_array_equal(taus[1], taus[0])
    else:
        assert diff < 1e-6 * (1.0 + float(np.max(np.abs(taus[0]))))
    # the posture acted: without it the torques differ
    r.update(q, v)
    bare = make_controller(name, **opts).compute(r, contacts, [_com(r, np.random.default_rng(seed))])
    assert np.max(np.abs(bare.tau - taus[0])) > 1e-3


def test_analytic_levels_depend_on_priority_only(talos):
    """A CoM task moved to the posture priority is a null-space level like the posture; a
    posture moved to priority 1 is a strict level, met exactly."""
    strict, posture = AnalyticController.levels(
        [wbc.ComTask(), wbc.PostureTask(talos), wbc.ComTask(priority=POSTURE_PRIORITY), wbc.ComTask(priority=3)]
    )
    assert [[t.priority for t in lv] for lv in strict] == [[0], [3]]
    assert [[t.priority for t in lv] for lv in posture] == [[POSTURE_PRIORITY, POSTURE_PRIORITY]]
    r = talos
    q, v, rng = _state(r, 0)
    r.update(q, v)
    contacts = _feet(r)
    post = wbc.PostureTask(r, joints=["arm_left_4_joint", "head_1_joint"], priority=1)
    post.set_reference(post.ref_pos + np.array([0.2, -0.2]))
    cmd = make_controller("analytic", reaction_force_control=False).compute(r, contacts, [_com(r, rng), post])
    assert cmd.status == "ok"
    qdd, _ = wbc.constrained_dynamics(r, contacts, q, v, cmd.tau)
    r.update(q, v)
    np.testing.assert_allclose(qdd[post.iv], post.desired_acceleration(r), atol=1e-8)


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize("name", CONTROLLERS)
def test_contact_on_a_misspelled_frame_raises(talos, name):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    frame = r.foot("left")
    bad = wbc.PlaneContact(frame[:-1] + "X", *r.sole_size)
    with pytest.raises(wbc.UnknownNameError, match=f"unknown frame.*did you mean.*{frame}"):
        make_controller(name).compute(r, [bad, _feet(r, ("right",))[0]], [wbc.ComTask()])


@pytest.mark.parametrize("name", CONTROLLERS)
def test_wrong_shaped_jacobian_raises(talos, name):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))

    class Short(wbc.ComTask):
        def jacobian(self, robot):
            return super().jacobian(robot)[:, :-1]

    with pytest.raises(wbc.ConfigError, match=rf"task 'com' \(Short\): jacobian\(robot\) has shape \(3, {r.nv - 1}\), "
                                               rf"expected \(3, {r.nv}\)"):
        make_controller(name).compute(r, _feet(r), [Short()])


@pytest.mark.parametrize("name", CONTROLLERS)
def test_a_string_where_a_task_belongs_raises(talos, name):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    with pytest.raises(wbc.ConfigError, match="a task must be a wbc Task.*str"):
        make_controller(name).compute(r, _feet(r), [wbc.ComTask(), "posture"])
    with pytest.raises(wbc.ConfigError, match="a contact must be a wbc Contact"):
        make_controller(name).compute(r, [r.foot("left")], [wbc.ComTask()])


def test_validation_runs_once_per_object(talos):
    """A task is validated the first time a controller sees it, not at every step."""
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    calls = []

    class Counted(wbc.ComTask):
        def validate(self, robot):
            calls.append(1)
            super().validate(robot)

    ctl = make_controller("analytic")
    task = Counted()
    task.set_reference(r.com)
    for _ in range(3):
        assert ctl.compute(r, _feet(r), [task]).ok
    assert len(calls) == 1


@pytest.mark.parametrize("name", ["qp", "analytic"])
def test_the_kept_split_follows_the_tasks_and_contacts(talos, name):
    """The template keeps the last step's split while the same objects come back unchanged: a
    task switched off, a force task's contact replaced, a new contact list or a bad task in
    the same list still change the step as a fresh controller computes it."""
    r = talos
    q, v, rng = _state(r, 3)
    r.update(q, v)
    feet = _feet(r)
    com, posture = _com(r, rng), wbc.PostureTask(r, kp=30.0)
    force = wbc.ContactForceTask(feet[0], np.array([0.0, 0.0, 400.0, 0.0, 0.0, 0.0]), components=[2], weight=1e-3)
    ctl = make_controller(name)
    tasks = [com, posture, force]

    def fresh(contacts, ts):
        return make_controller(name).compute(r, contacts, ts).tau

    for _ in range(2):  # the second step is served by the kept split
        tau = ctl.compute(r, feet, tasks).tau
    assert np.abs(tau - fresh(feet, tasks)).max() < 1e-9
    posture.active = False  # an inactive task leaves the step
    tau = ctl.compute(r, feet, tasks).tau
    assert np.abs(tau - fresh(feet, tasks)).max() < 1e-9
    assert np.abs(tau - fresh(feet, [com, force])).max() < 1e-9
    posture.active = True
    force.contact = feet[1]  # a force task on the other contact: its revision changes
    tau = ctl.compute(r, feet, tasks).tau
    assert np.abs(tau - fresh(feet, tasks)).max() < 1e-9
    one = feet[:1]  # the other contact gone: the force task of the missing contact is dropped
    tau = ctl.compute(r, one, tasks).tau
    assert np.abs(tau - fresh(one, [com, posture])).max() < 1e-9
    tasks.append("posture")
    with pytest.raises(wbc.ConfigError, match="a task must be a wbc Task.*str"):
        ctl.compute(r, feet, tasks)


def test_task_validate_names_the_task_and_the_shapes(talos):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))

    class BadDrift(wbc.ComTask):
        def drift(self, robot):
            return np.zeros(2)

    class BadError(wbc.ComTask):
        def error(self, robot):
            return np.zeros(3)

    with pytest.raises(wbc.ConfigError, match=r"'com' \(BadDrift\): drift\(robot\) has shape \(2,\), expected \(3,\)"):
        BadDrift().validate(r)
    with pytest.raises(wbc.ConfigError, match=r"BadError.*must return \(e, ė\)"):
        BadError().validate(r)
    for t in (wbc.ComTask(), wbc.PostureTask(r), wbc.FrameTask(r.profile.torso, "orientation")):
        t.validate(r)  # the built-in tasks pass
    with pytest.raises(wbc.UnknownNameError, match="did you mean"):
        wbc.FrameTask(r.profile.torso + "x").validate(r)
    c = wbc.PlaneContact(r.foot("left"), *r.sole_size)
    c.validate(r)
    wbc.ContactForceTask(c).validate(r)


# --------------------------------------------------------------------------- fallback
@pytest.mark.parametrize("name", CONTROLLERS)
def test_forced_failure_gives_the_documented_fallback(talos, name, monkeypatch):
    """hold_steps = 2: a good step, then failures: the good command twice (``hold``), then the
    gravity compensation of the static contact solution (``gravity``); a good step recovers."""
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    contacts = _feet(r)
    com = wbc.ComTask()
    com.set_reference(r.com)
    tasks = [com, wbc.PostureTask(r)]
    ctl = make_controller(name)
    ctl.fallback = FallbackPolicy(hold_steps=2)  # the base's policy, the same attribute in every controller
    good = ctl.compute(r, contacts, tasks)
    assert good.status == "ok"

    def fail(*args, **kw):
        raise NumericalFailure("forced", status="infeasible", info={"forced": True})

    monkeypatch.setattr(ctl, "_step", fail)
    held = [ctl.compute(r, contacts, tasks) for _ in range(2)]
    for cmd in held:
        assert cmd.status == "infeasible" and not cmd.ok
        assert cmd.info["fallback"] == "hold" and cmd.info["forced"] and cmd.info["error"] == "forced"
        np.testing.assert_array_equal(cmd.tau, good.tau)
    grav = ctl.compute(r, contacts, tasks)
    tau_g, wr_g = gravity_command(r, contacts)
    assert grav.info["fallback"] == "gravity" and ctl.failures == 3
    np.testing.assert_array_equal(grav.tau, tau_g)
    np.testing.assert_array_equal(np.concatenate(grav.wrenches), np.concatenate(wr_g))
    # the gravity command's wrenches hold the robot's weight (an independent check of what it is)
    f_world = sum(r.placement(c.frame).rotation @ w[:3] for c, w in zip(contacts, grav.wrenches, strict=True))
    np.testing.assert_allclose(f_world, [0.0, 0.0, r.mass * 9.81], atol=1e-6 * r.mass * 9.81)
    monkeypatch.undo()
    assert ctl.compute(r, contacts, tasks).status == "ok"


@pytest.mark.parametrize("name", ["analytic", "analytic_plain"])
def test_a_failed_factorisation_is_a_failure_not_an_exception(talos, name, monkeypatch):
    """A LinAlgError inside the analytic step becomes NumericalFailure; any other exception (a
    programming error) propagates. Both builds of the step's terms are patched: the reference's
    (``contact_dynamics``) and the compiled fast path's (``fast_terms``, the default)."""
    import wbc.controllers.analytic as analytic

    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    contacts = _feet(r)

    def singular(*a, **k):
        raise np.linalg.LinAlgError("forced singular matrix")

    monkeypatch.setattr(analytic, "contact_dynamics", singular)
    monkeypatch.setattr(analytic, "fast_terms", singular)
    cmd = make_controller(name).compute(r, contacts, [wbc.ComTask()])
    assert cmd.status == "failed" and cmd.info["fallback"] == "gravity"
    assert "forced singular matrix" in cmd.info["error"]

    def bug(*a, **k):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(analytic, "contact_dynamics", bug)
    monkeypatch.setattr(analytic, "fast_terms", bug)
    with pytest.raises(ZeroDivisionError):
        make_controller(name).compute(r, contacts, [wbc.ComTask()])


# --------------------------------------------------------------------------- one reference type
def test_reference_or_positional_set_the_same(talos):
    r = talos
    rng = np.random.default_rng(7)
    p, v, a = rng.standard_normal((3, 3))
    t1, t2 = wbc.ComTask(axes="xz"), wbc.ComTask(axes="xz")
    t1.set_reference(p, v, a)
    t2.set_reference(Reference(p, v, a))
    for name in ("ref_pos", "ref_vel", "ref_acc"):
        np.testing.assert_array_equal(getattr(t1, name), getattr(t2, name))
    np.testing.assert_array_equal(t1.ref_acc, a[[0, 2]])
    with pytest.raises(wbc.ConfigError, match="either a Reference"):
        t1.set_reference(Reference(p), v)
    with pytest.raises(wbc.ConfigError, match=r"'com'.*3 values.*\(2,\)"):
        t1.set_reference(p[:2])
    post = wbc.PostureTask(r)
    post.set_reference(post.ref_pos + 0.1, acceleration=np.ones(r.na))
    np.testing.assert_array_equal(post.ref_vel, np.zeros(r.na))
    np.testing.assert_array_equal(post.ref_acc, np.ones(r.na))


def test_frame_reference_forms(talos):
    """A FrameTask's position is a pin.SE3 (or a (rotation, position) pair), a (3,) position
    (rotation kept) or a (3, 3) rotation (position kept); velocity and acceleration are (6,)
    world-aligned; any other shape is refused, naming the forms."""
    R = pin.exp3(np.array([0.1, -0.2, 0.3]))
    p = np.array([0.1, 0.2, 0.3])
    t = wbc.FrameTask(talos.profile.torso, "orientation")
    t.set_reference(pin.SE3(R, p), velocity=np.arange(6.0), acceleration=np.arange(6.0) + 10)
    np.testing.assert_array_equal(t.ref.rotation, R)
    np.testing.assert_array_equal(t.ref_twist, np.arange(6.0))
    np.testing.assert_array_equal(t.ref_acc, [13.0, 14.0, 15.0])  # the orientation rows
    t.set_reference(2 * p)
    np.testing.assert_array_equal(t.ref.translation, 2 * p)
    np.testing.assert_array_equal(t.ref.rotation, R)
    np.testing.assert_array_equal(t.ref_twist, np.zeros(6))
    t.set_reference(np.eye(3))
    np.testing.assert_array_equal(t.ref.rotation, np.eye(3))
    np.testing.assert_array_equal(t.ref.translation, 2 * p)
    forms = "pin.SE3, a \\(rotation, position\\) pair, a \\(3,\\) position or a \\(3, 3\\) rotation"
    with pytest.raises(wbc.ConfigError, match=forms):
        t.set_reference(np.zeros(4))


def test_contact_force_task_is_a_task_of_role_force(talos):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    c = wbc.PlaneContact(r.foot("left"), *r.sole_size)
    ft = wbc.ContactForceTask(c, np.arange(6.0), components=[2, 3], weight=0.5, priority=2)
    assert isinstance(ft, wbc.Task) and ft.role == "force" and wbc.ComTask.role == "motion"
    assert ft.priority == 2 and ft.dim == 2
    np.testing.assert_array_equal(ft.weight, [0.5, 0.5])
    np.testing.assert_array_equal(ft.target, [2.0, 3.0])
    ft.set_reference(Reference(np.ones(6)))
    np.testing.assert_array_equal(ft.target, [1.0, 1.0])
    np.testing.assert_array_equal(ft.jacobian(r), c.terms(r).J[[2, 3]])
    with pytest.raises(wbc.ConfigError, match="velocity and acceleration must be None"):
        ft.set_reference(np.ones(6), np.ones(6))
    with pytest.raises(wbc.ConfigError, match="6 values"):
        ft.set_reference(np.ones(3))
    with pytest.raises(wbc.ConfigError, match="needs a wbc Contact"):
        wbc.ContactForceTask("left_sole")
    with pytest.raises(wbc.ConfigError, match="no motion error"):
        ft.error(r)


# --------------------------------------------------------------------------- docs/priorities.md
def test_priorities_doc_example_prints_its_recorded_output():
    """The measured example of docs/priorities.md, run as written, prints the recorded output
    (numbers to 1e-3 absolute, or both below 1e-8; the same words and statuses)."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "priorities.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    recorded = re.search(r"```text\n(.*?)```", text, re.S).group(1).strip().splitlines()
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "docs/priorities.md", "exec"), {"__name__": "priorities_doc"})
    printed = out.getvalue().strip().splitlines()
    assert len(printed) == len(recorded)
    num = r"[-+]?\d+\.?\d*(?:e[-+]?\d+)?"
    for got, want in zip(printed, recorded, strict=True):
        assert re.sub(num, "#", got) == re.sub(num, "#", want), (got, want)
        for g, w in zip(map(float, re.findall(num, got)), map(float, re.findall(num, want)), strict=True):
            assert abs(g - w) <= 1e-3 or max(abs(g), abs(w)) < 1e-8, (got, want)
