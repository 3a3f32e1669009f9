"""The analytic fast step's Python around its compiled call (``analytic_terms.fast_terms``): the
compiled call's arguments are kept between steps (``StepRows.plan``) and, on a step that keeps the
last one's objects, only the table's per-step part runs. What could go stale is checked against a
fresh controller at the same state (which builds every argument afresh), bit for bit: the
controller's settings changed between steps, a contact's ramp changed and changed back, the torque
limits replaced, the frame kernel's buffers moved (a frame registered), q and v arrays written in
place. ``step_ints``' packing is checked against the arrays it packs."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from test_analytic import _feet, _state, _tasks
from test_analytic_fast import _same_command

import wbc
from wbc.controllers.analytic import AnalyticController
from wbc.controllers.analytic_pass import step_ints, unpack_ints


def _step(ctrl, r, contacts, tasks, i: int):
    q, v = _state(r, i)
    r.update(q, v)
    return ctrl.compute(r, contacts, tasks)


def test_kept_arguments_follow_settings_ramps_limits_and_moved_buffers(robot):
    """One controller steps Talos in double support while its settings, the contacts' ramps, the
    torque limits and the frame kernel's buffers change between steps; at each change and at the
    two steps after it (the same objects again: the kept arguments), its command equals, bit for
    bit, a fresh controller's with the same settings on a twin scene (the same tasks and contacts,
    other objects: a fresh controller's first step may touch its objects' revisions)."""
    r = robot
    q, v = _state(r, 0)
    r.update(q, v)
    scene, twin = (_feet(r), _tasks(r, 0)), (_feet(r), _tasks(r, 0))
    ctrl = AnalyticController()
    real = r.tau_max
    settings = {}

    def setting(name, value):
        settings[name] = value
        setattr(ctrl, name, value)

    def ramp(value):
        for contacts, _ in (scene, twin):
            contacts[0].ramp = value

    def register_frame():  # a frame no task uses: the frame kernel's buffer grows and moves
        gen = r.frame_kernel.generation
        r.frame_slot(r.frame_id(r.hand("left")), pin.WORLD)
        assert r.frame_kernel.generation != gen

    changes = [
        ("none", lambda: None),
        ("clamp off", lambda: setting("reaction_force_control", False)),
        ("clamp on", lambda: setting("reaction_force_control", True)),
        ("V.A off", lambda: setting("internal_forces", False)),
        ("V.A on", lambda: setting("internal_forces", True)),
        ("clamp iterations", lambda: setting("clamp_iterations", 1)),
        ("rank_tol", lambda: setting("rank_tol", 1e-7)),
        ("ramp", lambda: ramp(0.3)),
        ("ramp back", lambda: ramp(1.0)),
        ("limits", lambda: setattr(r, "tau_max", real * 0.2)),  # step 6 runs
        ("limits back", lambda: setattr(r, "tau_max", real)),
        ("frame registered", register_frame),
    ]
    kept, saturated, clamped = [], [], []
    try:
        for i, (_, change) in enumerate(changes):
            change()
            for k in range(3):
                cmd = _step(ctrl, r, *scene, 3 * i + k)
                kept.append(ctrl._split_kept)
                saturated.append(cmd.info["saturated"])
                clamped.append(cmd.info.get("clamped_rows", -1))
                assert cmd.info["path"] == "fast"
                fresh = AnalyticController()
                for name, value in settings.items():
                    setattr(fresh, name, value)
                _same_command(cmd, fresh.compute(r, *twin))
    finally:
        r.tau_max = real
    assert all(kept[2:])  # every step after the first two (the first touches revisions) kept the split
    # the lowered limits bound; other steps are unsaturated (step 6 skipped): both branches ran
    assert max(saturated[27:30]) > 0 and min(saturated) == 0
    assert max(clamped) > 0 and clamped[3:6] == [-1] * 3  # the clamp acted, and not while off


def test_kept_arguments_follow_a_ramp_moving_below_one(robot):
    """A transition's ramp moving at every step below 1 (the upper bound's row kept, its bound
    moving: the kept plan's conditions take the new right-hand side only): each kept step equals,
    bit for bit, a fresh controller's on a twin scene, and the ramped bound binds (the clamp acts
    on it and holds it)."""
    r = robot
    r.update(r.q_nominal, np.zeros(r.nv))  # one state: only the ramp moves
    scene, twin = (_feet(r), _tasks(r, 0)), (_feet(r), _tasks(r, 0))
    ctrl = AnalyticController()
    ramps = (0.3, 0.3, 0.3, 0.2, 0.1, 0.08, 0.06, 0.05)
    kept, cmds = [], []
    for ramp in ramps:  # the kept steps first: a fresh controller between them would make other rows
        scene[0][0].ramp = ramp
        cmds.append(ctrl.compute(r, *scene))
        kept.append(ctrl._split_kept)
    assert all(kept[2:])
    margin = []
    for ramp, cmd in zip(ramps, cmds, strict=True):
        twin[0][0].ramp = ramp
        assert cmd.info["path"] == "fast"
        _same_command(cmd, AnalyticController().compute(r, *twin))
        margin.append(twin[0][0].fz_upper() - float(cmd.wrenches[0][2]))
    assert min(margin) > -1e-6 and min(margin[3:]) < 1e-6  # the moving bound binds, and holds


def test_kept_arguments_read_q_and_v_written_in_place(robot):
    """A loop that writes its q and v arrays in place and updates the robot with the same arrays:
    the kept step reads the new state (its command equals a fresh controller's, and differs from
    the step before)."""
    r = robot
    contacts, tasks = _feet(r), _tasks(r, 0)
    q, v = _state(r, 0)
    q, v = q.copy(), v.copy()
    ctrl = AnalyticController()
    last = None
    for i in range(4):
        qi, vi = _state(r, i)
        q[:], v[:] = qi, vi
        r.update(q, v)
        cmd = ctrl.compute(r, contacts, tasks)
        _same_command(cmd, AnalyticController().compute(r, contacts, tasks))
        if last is not None:
            assert not np.array_equal(cmd.tau, last)
        last = cmd.tau.copy()


def test_step_ints_packs_what_unpack_ints_gives_back():
    """step_ints' head and unpack_ints' views: the levels, posture rows, clamp parameters and the
    V.A layout of random sizes come back as they went in."""
    rng = np.random.default_rng(3)
    for n_s, n_p, n_c in ((1, 0, 0), (3, 2, 2), (2, 1, 4)):
        lev = np.cumsum(np.concatenate([[0], rng.integers(1, 7, n_s)]))
        post = rng.integers(0, 40, (n_p, 3))
        layout = (rng.integers(0, 2, n_c), rng.integers(0, 30, n_c), rng.integers(-1, 6, (n_c, 3)),
                  rng.integers(0, 2, n_c))
        ip = step_ints(True, 6, n_c > 1, False, 5, lev, post, layout)
        assert ip.dtype == np.int64 and ip[:5].tolist() == [1, 6, int(n_c > 1), 0, 5]
        got = unpack_ints(ip)
        for a, b in zip(got, (lev, post, np.array([0, 5]), *layout), strict=True):
            np.testing.assert_array_equal(a, b)


def test_python_terms_robot_equals_the_compiled_terms(robot):
    """A robot off the compiled frame path (the rows by the tasks' Python terms, their arguments
    built at every step) gives the compiled terms' command to 1e-9 N·m over kept steps."""
    r = robot
    plain = wbc.load_robot(r.name, compiled_frames=False)
    assert plain.frame_kernel is None
    q, v = _state(r, 0)
    r.update(q, v)
    plain.update(q, v)  # the tasks' references are drawn near the state
    contacts, tasks = _feet(r), _tasks(r, 0)
    contacts_p, tasks_p = _feet(plain), _tasks(plain, 0)
    a, b = AnalyticController(), AnalyticController()
    for i in range(3):
        ta = _step(a, r, contacts, tasks, i).tau
        tb = _step(b, plain, contacts_p, tasks_p, i).tau
        np.testing.assert_allclose(ta, tb, rtol=0, atol=1e-9 * (1 + np.max(np.abs(tb))))
