"""The compiled terms of the built-in tasks and contacts (wbc.controllers.qp.terms).

The QP's default build on a robot of the compiled frame path makes every built-in task's and
contact's terms in compiled code from their declarations (``compiled_terms``); with
``compiled_terms=False`` it calls their Python ``terms``. Both must give the same command
(τ, q̈, wrenches to 1e-10) on seeded states of Talos and G1, double and single support, with
every built-in kind (CoM, frame pose, position and orientation with axes, posture, contact
force; plane, line and point contacts with stabilisation and moving references) and a user's
Python task and contact mixed in; also after references are replaced or changed in place
between steps. The rotation and rigid-motion logarithms are checked against pinocchio's.
The raw DAQP solve's torque-row screening must give the command of the unscreened solve, a
violation included (the re-solve with every row).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest
from numba import njit

import wbc
from wbc.controllers.qp import QpController
from wbc.controllers.qp import terms as qp_terms
from wbc.tasks import ContactForceTask, Task

TOL = 1e-10  # [N·m, rad/s², N]
SEEDS = range(4)


@njit
def _log3(R):
    return qp_terms.log3(R, 0)


@njit
def _log6(R, p):
    return qp_terms.log6(R, 0, p[0], p[1], p[2])


def test_the_logarithms_are_pinocchios():
    """log₃ and log₆ on seeded rotations: small angles (the series), general ones, and within
    1e-2 rad of π (the axis from the diagonal). log₃ against pin.log3; log₆ against pin.exp6
    (exp₆ of it is the motion again, to 1e-12; 1e-9 near π) and against pin.log6 where pinocchio's closed
    form is accurate (pinocchio's 1 − cos θ cancels below ~1e-2 rad: ~1e-16/θ² relative)."""
    rng = np.random.default_rng(0)
    worst = {"small": 0.0, "general": 0.0, "near_pi": 0.0}
    for i in range(300):
        axis = rng.standard_normal(3)
        axis /= np.linalg.norm(axis)
        kind = ("small", "general", "near_pi")[i % 3]
        angle = {"small": 10 ** rng.uniform(-9, -1.5), "general": rng.uniform(0.03, np.pi - 0.02),
                 "near_pi": np.pi - 10 ** rng.uniform(-6, -2.1)}[kind]
        R = pin.exp3(angle * axis)
        p = rng.standard_normal(3)
        w = np.array(_log3(R.flatten(order="F")))
        worst[kind] = max(worst[kind], np.abs(w - pin.log3(R)).max())
        m = np.array(_log6(R.flatten(order="F"), p))
        M = pin.exp6(pin.Motion(m))
        tol = 1e-9 if kind == "near_pi" else 1e-12  # near π: the axis from the diagonal
        assert np.abs(M.rotation - R).max() <= tol and np.abs(M.translation - p).max() <= tol, kind
        if kind == "general":
            assert np.abs(m - pin.log6(pin.SE3(R, p)).vector).max() <= 1e-12
    assert worst["small"] <= 1e-15 and worst["general"] <= 1e-12 and worst["near_pi"] <= 1e-9, worst


class Reach(Task):
    """A user's task (docs/custom_tasks.md's kind): the left hand's height, by the Python protocol."""

    def __init__(self, robot, z: float, **kw) -> None:
        super().__init__(1, **kw)
        self.frame, self.z = robot.hand("left"), z

    def jacobian(self, robot):
        return robot.jacobian(self.frame, pin.LOCAL_WORLD_ALIGNED)[2:3]

    def drift(self, robot):
        return robot.drift(self.frame, pin.LOCAL_WORLD_ALIGNED)[2:3]

    def error(self, robot):
        J = self.jacobian(robot)
        return np.array([self.z - robot.placement(self.frame).translation[2]]), -(J @ robot.v)


class SoftPlane(wbc.PlaneContact):
    """A user's contact whose stabilisation is its own: it declares no compiled terms."""

    def stabilisation(self, robot, J):
        return 0.5 * super().stabilisation(robot, J)


def _setup(robot, seed: int, support: str, *, user: bool):
    """A seeded state and a task set with every built-in kind (and a user's task and contact)."""
    rng = np.random.default_rng(seed)
    q = robot.q_nominal.copy()
    q[7:] += 0.03 * rng.standard_normal(robot.na)
    v = 0.2 * rng.standard_normal(robot.nv)
    robot.update(q, v)
    lx, ly = robot.sole_size
    sides = ("left", "right") if support == "double" else ("left",)
    kind = SoftPlane if user else wbc.PlaneContact
    contacts = [kind(robot.foot(sides[0]), lx, ly, kp=20.0, kd=8.0)]
    if len(sides) == 2:
        contacts.append(wbc.PlaneContact(robot.foot(sides[1]), lx, ly, kp=20.0, kd=8.0))
    for c in contacts:
        c.anchor(robot)
    # the anchors a little off: the stabilisation's log6 is not zero
    for c in contacts:
        c.oMc_ref = c.oMc_ref * pin.exp6(0.002 * rng.standard_normal(6))
    com = wbc.ComTask(kp=40.0)
    com.set_reference(robot.com + 0.01 * rng.standard_normal(3), 0.02 * rng.standard_normal(3))
    com_xy = wbc.ComTask(axes="xy", kp=10.0, weight=0.3)
    com_xy.set_reference(robot.com + 0.01 * rng.standard_normal(3))
    torso = wbc.FrameTask(robot.profile.torso, "orientation", kp=30.0, weight=0.1)
    torso.set_reference(robot.placement(robot.profile.torso).rotation @ pin.exp3(0.2 * rng.standard_normal(3)))
    base = wbc.FrameTask(robot.base_frame, "pose", kp=20.0, weight=0.1)
    base.set_reference(robot.placement(robot.base_frame) * pin.exp6(0.02 * rng.standard_normal(6)),
                       velocity=0.05 * rng.standard_normal(6), acceleration=0.1 * rng.standard_normal(6))
    hand = wbc.FrameTask(robot.hand("right"), "position", axes="xz", kp=15.0)
    hand.set_reference(robot.placement(robot.hand("right")).translation + 0.03 * rng.standard_normal(3))
    wrist = wbc.FrameTask(robot.hand("left"), "orientation", axes="y", kp=15.0, weight=0.5)
    wrist.set_reference(robot.placement(robot.hand("left")).rotation @ pin.exp3(0.1 * rng.standard_normal(3)))
    posture = wbc.PostureTask(robot)
    legs = wbc.PostureTask(robot, joints=robot.joint_names[:4], kp=5.0, weight=1e-2, name="legs")
    legs.set_reference(legs.ref_pos + 0.05 * rng.standard_normal(4))
    tasks = [com, com_xy, torso, base, hand, wrist, posture, legs]
    if support == "single":
        swing = wbc.FrameTask(robot.foot("right"), "pose", kp=30.0)
        swing.set_reference(robot.placement(robot.foot("right")) * pin.exp6(0.02 * rng.standard_normal(6)))
        tasks.append(swing)
    force = ContactForceTask(contacts[-1], np.array([0.0, 0.0, 300.0, 0.0, 0.0, 0.0]), components=[2, 3],
                             weight=1e-3)
    tasks.append(force)
    if user:
        tasks.append(Reach(robot, robot.placement(robot.hand("left")).translation[2] + 0.05, kp=10.0))
    return contacts, tasks


def _assert_same(a, b, what):
    assert a.status == b.status == "ok", (what, a.info, b.info)
    assert a.info["terms"] == "compiled" and b.info["terms"] == "python", what
    assert np.abs(a.tau - b.tau).max() <= TOL, (what, np.abs(a.tau - b.tau).max())
    assert np.abs(a.qdd - b.qdd).max() <= TOL, what
    for wa, wb in zip(a.wrenches, b.wrenches, strict=True):
        # relative to the wrench: the two soles' internal-force split is the problem's weakest
        # direction (its weights 1e-4, 1e-7), where the order of the sums shows (measured up
        # to 2e-10 N on talos's ~540 N, 4e-13 of it)
        assert np.abs(wa - wb).max() <= TOL * max(1.0, float(np.abs(wb).max())), what


@pytest.fixture(scope="module", params=["talos", "g1"])
def compiled_robot(request):
    return wbc.load_robot(request.param, compiled_frames=True)


@pytest.mark.parametrize("user", [False, True], ids=["built-in", "with-user-task-and-contact"])
@pytest.mark.parametrize("support", ["double", "single"])
def test_compiled_and_python_terms_give_the_same_command(compiled_robot, support, user):
    robot = compiled_robot
    for seed in SEEDS:
        contacts, tasks = _setup(robot, seed, support, user=user)
        fast, ref = QpController(), QpController(compiled_terms=False)
        a, b = fast.compute(robot, contacts, tasks), ref.compute(robot, contacts, tasks)
        _assert_same(a, b, (robot.name, support, seed))
        # the problem is not trivial: the tasks move the robot, the force task pulls f_z up
        assert np.abs(a.qdd).max() > 1e-2


def test_the_compiled_terms_follow_replaced_and_changed_references(compiled_robot):
    """Between steps: references replaced (new arrays, a new placement for a contact) and
    changed in place; gains reassigned; a contact given a moving reference; the commands
    stay equal to the Python path's at every step."""
    robot = compiled_robot
    contacts, tasks = _setup(robot, 7, "double", user=False)
    com, base, posture = tasks[0], tasks[3], tasks[6]
    fast, ref = QpController(), QpController(compiled_terms=False)
    rng = np.random.default_rng(7)
    q0 = robot.q.copy()
    for k in range(6):
        q = q0.copy()
        q[7:] += 0.01 * rng.standard_normal(robot.na)
        robot.update(q, 0.1 * rng.standard_normal(robot.nv))
        if k == 1:
            com.set_reference(robot.com + [0.02, -0.01, 0.0])  # a new array
        elif k == 2:
            com.ref_pos[0] += 0.01  # in place
            posture.ref_pos[3] += 0.1
            base.ref.translation = base.ref.translation + 0.01  # in the placement, in place
        elif k == 3:
            posture.set_gains(20.0)  # written in place
            contacts[0].kp = 40.0
        elif k == 4:
            M = robot.placement(contacts[1].frame)
            contacts[1].set_reference(M, velocity=0.01 * rng.standard_normal(6),
                                      acceleration=0.1 * rng.standard_normal(6))
        elif k == 5:
            contacts[1].anchor(robot)  # back to a fixed contact
        _assert_same(fast.compute(robot, contacts, tasks), ref.compute(robot, contacts, tasks), k)


def test_line_and_point_contacts_and_the_generic_internal_forces(compiled_robot):
    """Feet on lines and a hand on a point (the generic internal-force path reads the
    contacts' centres and rotations that the compiled terms write)."""
    robot = compiled_robot
    for seed in SEEDS:
        _, tasks = _setup(robot, seed, "double", user=False)
        ly = robot.sole_size[1]
        contacts = [wbc.LineContact(robot.foot(s), ly, kp=10.0, kd=4.0) for s in ("left", "right")]
        contacts.append(wbc.PointContact(robot.hand("right"), mu=0.6, kd=3.0))
        for c in contacts:
            c.anchor(robot)
        tasks = [t for t in tasks if t.role == "motion"]
        a = QpController().compute(robot, contacts, tasks)
        b = QpController(compiled_terms=False).compute(robot, contacts, tasks)
        _assert_same(a, b, seed)


def test_a_derived_task_or_contact_that_overrides_the_protocol_declares_nothing(compiled_robot):
    """A subclass of a built-in task that overrides one of the protocol's methods, or of a
    contact that overrides its stabilisation, gets its own Python terms; one that overrides
    nothing keeps the declaration."""

    class Lazy(wbc.FrameTask):
        def error(self, robot):
            e, de = super().error(robot)
            return 0.5 * e, de

    class Same(wbc.FrameTask):
        pass

    robot = compiled_robot
    f = robot.base_frame
    assert Lazy(f, "orientation").compiled_terms(robot) is None
    assert Same(f, "orientation").compiled_terms(robot) is not None
    assert SoftPlane(robot.foot("left"), 0.2, 0.1).compiled_terms(robot) is None
    assert wbc.PlaneContact(robot.foot("left"), 0.2, 0.1).compiled_terms(robot) is not None
    assert Reach(robot, 0.5).compiled_terms(robot) is None


def test_pinocchios_frame_path_keeps_the_python_terms():
    robot = wbc.load_robot("talos", compiled_frames=False)
    contacts, tasks = _setup(robot, 0, "double", user=False)
    cmd = QpController().compute(robot, contacts, tasks)
    assert cmd.ok and cmd.info["terms"] == "python" and cmd.info["path"] == "compiled"


def test_the_default_robot_takes_the_compiled_terms(talos):
    assert talos.compiled_frames
    contacts, tasks = _setup(talos, 0, "double", user=False)
    cmd = QpController().compute(talos, contacts, tasks)
    assert cmd.ok and cmd.info["terms"] == "compiled" and cmd.info["path"] == "compiled"


def test_torque_row_screening_gives_the_unscreened_command():
    """A quiet step (torques far from the limits) leaves the torque rows out of the next one;
    a next step that asks for more than the limits allow is solved again with every row.
    Each step equals the solve with every row (``screen_torque_rows=False``)."""
    robot = wbc.load_robot("talos", compiled_frames=True)
    contacts, tasks = _setup(robot, 1, "double", user=False)
    tasks = [t for t in tasks if t.role == "motion"]
    screened, full = QpController(), QpController(screen_torque_rows=False)
    seen = []
    q0, com0 = robot.q.copy(), robot.com.copy()
    for k, push in enumerate((0.0, 0.0, 0.0, 3.0, 0.0, 0.0)):
        robot.update(q0, np.zeros(robot.nv))
        tasks[0].set_reference(com0, acceleration=np.array([push * 9.81, 0.0, 0.0]))
        tasks[0].set_gains(40.0 if not push else 4000.0)
        a, b = screened.compute(robot, contacts, tasks), full.compute(robot, contacts, tasks)
        assert a.status == b.status == "ok", (k, a.info)
        assert np.abs(a.tau - b.tau).max() <= 1e-9, (k, a.info["torque_rows"])
        seen.append(a.info["torque_rows"])
        if push:
            assert np.abs(b.tau).max() >= 0.999 * robot.tau_max[np.argmax(np.abs(b.tau) / robot.tau_max)]
    assert seen[0] == "all" and "screened" in seen[1:3] and seen[3] == "resolved", seen


def test_a_transition_ramp_keeps_the_step_and_its_bounds(compiled_robot):
    """A contact's ramp moving at every step (a transition) keeps the last step's build
    (``Builder.build_kept``: no general build) with the ramped f_z bound written: each step's
    command equals a fresh controller's (the general build), and the bound binds."""
    robot = compiled_robot
    contacts, tasks = _setup(robot, 3, "double", user=False)
    tasks = [t for t in tasks if t.role == "motion"]
    kept = QpController()
    general_builds = []
    build = kept._builder.build_compiled_into
    kept._builder.build_compiled_into = lambda *a, **k: general_builds.append(1) or build(*a, **k)
    c = contacts[1]
    ramps = (1.0, 1.0, 0.6, 0.3, 0.1, 0.05, 0.4)
    steps = []
    for ramp in ramps:
        c.ramp = ramp
        steps.append(kept.compute(robot, contacts, tasks))
    # the first two steps build (the base template validates its split at the first repeat)
    assert len(general_builds) == 2, len(general_builds)
    bound = []
    for k, (ramp, a) in enumerate(zip(ramps, steps, strict=True)):  # each kept step against the
        c.ramp = ramp                                                # general build of a fresh one
        b = QpController().compute(robot, contacts, tasks)
        assert a.status == b.status == "ok", (k, a.info)
        assert np.abs(a.tau - b.tau).max() <= TOL, (k, np.abs(a.tau - b.tau).max())
        assert np.abs(a.wrenches[1] - b.wrenches[1]).max() <= TOL * np.abs(b.wrenches[1]).max(), k
        bound.append(c.fz_upper() - float(b.wrenches[1][2]))
    assert min(bound) > -1e-6 and min(bound) < 1e-6 < max(bound), bound  # the bound binds and holds


def test_the_raw_solve_equals_the_solver_objects(compiled_robot):
    robot = compiled_robot
    for seed in SEEDS:
        contacts, tasks = _setup(robot, seed, "single", user=False)
        a = QpController().compute(robot, contacts, tasks)
        b = QpController(raw=False).compute(robot, contacts, tasks)
        assert "torque_rows" in a.info and "torque_rows" not in b.info
        assert np.abs(a.tau - b.tau).max() <= TOL


def test_the_direct_and_the_wrapped_daqp_call_give_the_same_command(compiled_robot):
    """The raw solve by DAQP's C solver called directly (its fixed buffers expanded by address,
    ``terms.finish_at``) and by ``daqp.solve`` (an option the direct call does not set:
    ``terms.finish`` on its fresh arrays) command the same, step after step (warm starts)."""
    robot = compiled_robot
    contacts, tasks = _setup(robot, 2, "double", user=False)
    direct, wrapped = QpController(), QpController(solver_options={"eps_prox": 0.0})
    for _ in range(3):
        a, b = direct.compute(robot, contacts, tasks), wrapped.compute(robot, contacts, tasks)
        assert a.ok and b.ok and a.info["active_rows"] == b.info["active_rows"]
        assert np.abs(a.tau - b.tau).max() <= TOL
    kb_a, kb_b = direct.layout.kernel, wrapped.layout.kernel
    assert type(kb_a.raw_calls[True]).__name__ == "DaqpCall" and kb_a.solved[True] is not None
    assert type(kb_b.raw_calls[True]).__name__ == "_WrappedCall" and kb_b.solved[True] is None


def test_the_compiled_terms_add_no_specialisation_in_the_loop(compiled_robot):
    """Construction compiles (or loads) the one specialisation a step calls."""
    QpController()
    before = [list(f.signatures) for f in (qp_terms.step, qp_terms.finish, qp_terms.complete)]
    robot = compiled_robot
    for support in ("double", "single"):
        contacts, tasks = _setup(robot, 2, support, user=True)
        assert QpController().compute(robot, contacts, tasks).info["terms"] == "compiled"
    assert [list(f.signatures) for f in (qp_terms.step, qp_terms.finish, qp_terms.complete)] == before


@pytest.mark.slow
def test_a_cold_start_compiles_once_and_says_so(tmp_path):
    """In a fresh numba cache, building the QP controller and a compiled-frames robot compiles
    their kernels and says so on stderr; a second process on that cache loads them silently."""
    code = ("import wbc\nfrom wbc.controllers.qp import QpController\n"
            "wbc.load_robot('g1', compiled_frames=True)\nQpController()\n")
    env = {"NUMBA_CACHE_DIR": str(tmp_path), "PYTHONPATH": ":".join(sys.path)}
    import os

    env = {**os.environ, **env}
    first = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=1800)
    assert first.returncode == 0, first.stderr
    assert "wbc: compiled" in first.stderr and "QP controller" in first.stderr, first.stderr
    assert "compiled frame terms" in first.stderr
    second = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=1800)
    assert second.returncode == 0, second.stderr
    assert "wbc: compiled" not in second.stderr, second.stderr


def test_the_compiled_terms_allocate_nothing(compiled_robot):
    """The terms part of the compiled step (every record's rows) writes into the table's
    buffers and its scratch: no allocation but the one wrapper numba makes per array argument
    it unboxes (4 here), counted by numba's allocator (a control that does allocate shows the
    counter works)."""
    from numba.core.runtime import _nrt_python, rtsys

    robot = compiled_robot
    contacts, tasks = _setup(robot, 3, "double", user=False)
    ctrl = QpController()
    assert ctrl.compute(robot, contacts, tasks).info["terms"] == "compiled"
    tab = ctrl.layout.kernel.table
    _nrt_python.memsys_enable_stats()
    try:
        n0 = rtsys.get_allocation_stats().alloc
        _allocates(3)
        assert rtsys.get_allocation_stats().alloc == n0 + 1
        n0 = rtsys.get_allocation_stats().alloc
        for _ in range(3):
            qp_terms.fill_terms(tab.t, tab.fv, robot.q, robot.v)
        assert rtsys.get_allocation_stats().alloc == n0 + 3 * 4
    finally:
        _nrt_python.memsys_disable_stats()


@njit
def _allocates(n):
    return np.empty(n)


@pytest.mark.slow
@pytest.mark.parametrize("task,duration", [("walk", 3.0), ("wipe_window", 4.0)])
def test_closed_loops_agree_with_the_python_terms(task, duration):
    """A walk (contacts made and broken, swing-foot references set every step) and the window
    wipe (a hand contact with a moving reference and a contact-force task) in closed loop: the
    compiled terms' torques follow the Python terms' (the robot on the compiled frame path in
    both, ``compiled_terms`` on and off) to 1e-8 N·m at every step (measured ~4e-11)."""
    from wbc.behaviour import load_behaviour
    from wbc.runner import RunConfig, run

    bcls = load_behaviour(task)

    class Compiled(bcls):
        def __init__(self, robot, **kw):
            robot.use_compiled_frames(True)
            super().__init__(robot, **kw)

    taus, paths = {}, {}
    for on in (True, False):
        tau, path = [], set()

        def record(i, t, sim, cmd, tau=tau, path=path):
            tau.append(cmd.tau.copy())
            path.add(cmd.info.get("terms"))

        run(RunConfig(task=task, controller="qp", duration=duration, controller_options={"compiled_terms": on}),
            behaviour_cls=Compiled, on_step=record)
        taus[on], paths[on] = np.array(tau), path
    assert paths[True] == {"compiled"} and paths[False] == {"python"}
    assert taus[True].shape == taus[False].shape == (int(round(duration / 1e-3)), taus[True].shape[1])
    assert np.abs(taus[True] - taus[False]).max() <= 1e-8


def test_a_ramp_is_read_at_every_step_without_a_new_declaration(talos):
    """A schedule assigns ``ramp`` at every step: it leaves the contact's revision (so the table
    keeps its record) and still bounds f_z, as a fresh controller's first step has it."""
    contacts, tasks = _setup(talos, 3, "double", user=False)
    warm = QpController(screen_torque_rows=False)
    before = warm.compute(talos, contacts, tasks)
    c = contacts[0]
    rev = c.revision
    c.ramp = 0.3  # 0.3 × ramp_force (1000 N): below the ~450 N this sole carries
    assert c.revision == rev
    ramped = warm.compute(talos, contacts, tasks)
    fresh = QpController(screen_torque_rows=False).compute(talos, contacts, tasks)
    assert ramped.ok and fresh.ok
    assert np.abs(ramped.tau - fresh.tau).max() <= 1e-10
    assert ramped.wrenches[0][2] <= 0.3 * c.ramp_force + 1e-6 < before.wrenches[0][2]
    c.kp = 25.0  # a declaration's value: a new revision
    assert c.revision > rev


def test_the_fz_bounds_follow_the_ramp_and_the_force_limits(talos):
    """The f_z bounds are written only when a contact, its ramp or its revision changed: a
    ramp assigned back and forth and an f_max replaced each bound the next step as a fresh
    controller's first step has it (the layout's bounds are the contact's own)."""
    contacts, tasks = _setup(talos, 4, "double", user=False)
    warm = QpController(screen_torque_rows=False)
    c = contacts[0]
    for ramp, f_max in ((1.0, np.inf), (0.3, np.inf), (1.0, np.inf), (1.0, 320.0), (0.2, 320.0)):
        c.ramp, c.f_max = ramp, f_max
        for _ in range(2):
            cmd = warm.compute(talos, contacts, tasks)
        fresh = QpController(screen_torque_rows=False).compute(talos, contacts, tasks)
        assert cmd.ok and fresh.ok
        assert np.abs(cmd.tau - fresh.tau).max() <= 1e-10, (ramp, f_max)
        lay = warm.layout
        rz = lay.fz_rows[0]
        assert (lay.l[rz], lay.u[rz]) == (c.fz_lower(), c.fz_upper())
        assert cmd.wrenches[0][2] <= c.fz_upper() + 1e-6


def test_a_reference_set_at_every_step_is_written_in_place(talos):
    """``set_reference`` stores a copy first, then writes into the task's own arrays and
    placement: no new declaration at each step (the revision stays), the caller's arrays
    never held, and the compiled terms read the new values (the command equals the Python
    terms' one)."""
    contacts, tasks = _setup(talos, 4, "double", user=False)
    com, base = tasks[0], tasks[3]
    fast, ref = QpController(), QpController(compiled_terms=False)
    fast.compute(talos, contacts, tasks)
    p = talos.com + 0.01
    com.set_reference(p)
    held, rev = (com.ref_pos, com.ref_vel, com.ref_acc), com.revision
    p[0] += 1.0  # the caller's array: not the task's
    assert com.ref_pos[0] == pytest.approx(p[0] - 1.0)
    M = base.ref * pin.exp6(0.05 * np.ones(6))
    place, brev = base.ref, base.revision
    com.set_reference(talos.com - 0.02, np.full(3, 0.1), np.full(3, 0.2))
    base.set_reference(M, velocity=0.1 * np.ones(6))
    assert all(a is b for a, b in zip((com.ref_pos, com.ref_vel, com.ref_acc), held, strict=True))
    assert com.revision == rev and base.ref is place and base.revision == brev
    base.active = True  # a behaviour may assign it at every step: read afresh, no new declaration
    assert base.revision == brev
    assert np.allclose(com.ref_pos, talos.com - 0.02) and np.allclose(base.ref.homogeneous, M.homogeneous)
    _assert_same(fast.compute(talos, contacts, tasks), ref.compute(talos, contacts, tasks), "in place")


def test_gains_set_at_every_step_are_read_in_place(compiled_robot):
    """set_gains writes into the task's own arrays (its revision and arrays kept: no re-declaration),
    and the kept compiled build follows: its command equals a fresh controller's, and differs from
    the command under the old gains (the change reaches the torques)."""
    robot = compiled_robot
    contacts, tasks = _setup(robot, 7, "double", user=False)
    kept = QpController()
    before = kept.compute(robot, contacts, tasks).tau.copy()
    for task in tasks:
        if task.role != "motion" or not np.any(task.kp):
            continue
        kp, kd, rev = task.kp, task.kd, task.revision
        task.set_gains(3.0 * task.kp)
        assert task.kp is kp and task.kd is kd and task.revision == rev, task
        np.testing.assert_array_equal(task.kd, 2.0 * np.sqrt(task.kp))
    a, b = kept.compute(robot, contacts, tasks), QpController().compute(robot, contacts, tasks)
    assert a.status == b.status == "ok", (a.info, b.info)
    assert np.abs(a.tau - b.tau).max() <= 1e-10
    assert np.abs(a.tau - before).max() > 1e-3


def test_a_kept_build_equals_a_fresh_controller_as_the_task_set_changes(compiled_robot):
    """One QP controller steps a scene that changes (a task's priority, a task switched off and on,
    a contact-force task added, a contact's friction and ramp, a contact removed, a task added): at
    each change and at the two steps after it (the same objects again: the kept split and build),
    its command equals a fresh controller's at the same state. A kept table or layout that outlived
    a change would give the old task set's torque."""
    r = compiled_robot
    contacts, tasks = _setup(r, 11, "double", user=False)
    tasks = [t for t in tasks if t.role == "motion"]
    foot = wbc.FrameTask(r.foot("right"), "position", kp=10.0)
    foot.set_reference(r.placement(r.foot("right")).translation)
    changes = [
        lambda: None,
        lambda: setattr(tasks[1], "priority", 1),
        lambda: setattr(tasks[0], "active", False),
        lambda: setattr(tasks[0], "active", True),
        lambda: tasks.append(wbc.ContactForceTask(contacts[1], [0, 0, 200.0, 0, 0, 0], components=[2])),
        lambda: setattr(contacts[0], "mu", 0.3),
        lambda: setattr(contacts[1], "ramp", 0.5),
        lambda: contacts.pop(),
        lambda: tasks.append(foot),
    ]
    ctrl = QpController()
    rng = np.random.default_rng(5)
    q0 = r.q.copy()
    for change in changes:
        change()
        for _ in range(3):
            q = q0.copy()
            q[7:] += 0.01 * rng.standard_normal(r.na)
            r.update(q, 0.1 * rng.standard_normal(r.nv))
            a, b = ctrl.compute(r, contacts, tasks), QpController().compute(r, contacts, tasks)
            assert a.status == b.status, (a.info, b.info)
            # 1e-9: a fresh controller solves its first step with every torque row, a kept one screens
            # them (test_torque_row_screening_gives_the_unscreened_command: 1e-9); a stale build is off by more
            assert np.abs(a.tau - b.tau).max() <= 1e-9
            assert np.abs(a.qdd - b.qdd).max() <= 1e-9


def test_direct_daqp_call_from_compiled_code_equals_daqp_solve():
    """The raw solve's compiled call (``DaqpCall.at`` through terms._call3, as
    terms.solve_finish makes it) is DAQP's own C call: the same x, multipliers, exit flag,
    iterations and warm start as ``daqp.solve``, solve after solve (values changed in place)."""
    import daqp
    from numba import carray, njit

    from wbc.controllers.qp.terms import _call3
    from wbc.frames import _int32s_at
    from wbc.solvers.daqp_backend import DaqpSolver, _direct_functions

    if _direct_functions() is None:
        pytest.skip("daqp version without a checked struct layout: the wrapped call is used")

    @njit
    def solve(at):
        _call3(at[0], at[1], at[2], at[3])
        res = carray(_int32s_at(at[1]), (10,))
        return res[8], res[9]

    rng = np.random.default_rng(7)
    n, m = 6, 9
    L = rng.standard_normal((n, n))
    H, g, C = L @ L.T + n * np.eye(n), rng.standard_normal(n), rng.standard_normal((m, n))
    bu, bl = rng.uniform(0.1, 1.0, m), -rng.uniform(0.1, 1.0, m)
    solver = DaqpSolver()
    sense_a, sense_b = np.zeros(m, dtype=np.intc), np.zeros(m, dtype=np.intc)
    call = solver.raw_call(H, g, C, bu, bl, sense_b)
    assert type(call).__name__ == "DaqpCall"
    active = 0
    for _ in range(5):
        x, _, flag, info = daqp.solve(H, g, C, bu, bl, sense_a, **solver.options)
        assert solve(call.at) == (flag, info["iterations"])
        assert np.array_equal(x, call.x) and np.array_equal(info["lam"], call.lam)
        assert np.array_equal(sense_a, sense_b)
        active += int(np.count_nonzero(call.lam))
        g += 2.0 * rng.standard_normal(n)
        bu *= 0.7
    assert active > 0  # rows were active: the multipliers were compared too
