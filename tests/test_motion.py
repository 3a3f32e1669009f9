"""wbc.motion's planners, force targets and measurements on their own, against independent checks.

* forces: the lighter foot's share at its boundary values, the split wrench back in the world,
  the least-torque distribution in floating-base equilibrium (against pinocchio's gravity), its kept
  tables (LeastTorqueWrenches) against a fresh solve, the sliding friction's direction and size,
  the stepped bound.
* ladder: the geometry on the rungs; the plan's continuity (each swing from one hold's place to
  the next, windows contiguous in time), the CoM path through its waypoints.
* gait: side steps (positions, alternation, timing); a humanoid's swing foot following a plan.
* jump: the lean polynomial's time derivatives by finite differences; rot_y against pinocchio.
* pose: PoseMinJerk's ends and its twist by finite differences of the rotation.
* measure: runs, longest run, path length on hand-made signals.
* tags: the behaviours tagged "quick" are the six of the quick benchmark; an unknown tag lists them.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from wbc.behaviour import behaviours_tagged
from wbc.contacts import PlaneContact, PointContact
from wbc.errors import ConfigError, UnknownNameError
from wbc.humanoid import HumanoidBehaviour
from wbc.motion.forces import (
    double_support_split,
    least_torque_wrenches,
    lighter_foot_share,
    sliding_friction,
    stepped_bound,
)
from wbc.motion.gait import side_step_plan
from wbc.motion.jump import lean_at, rot_y
from wbc.motion.ladder import ActiveWindow, ActiveWindows, ClimbPlan, LadderGeometry
from wbc.motion.measure import longest_run, path_length, runs
from wbc.motion.pose import PoseMinJerk
from wbc.robot import load_robot
from wbc.sim.props import Ladder
from wbc.trajectories import FootstepPlan, swing_trajectory


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


# ---------------------------------------------------------------------- forces
def test_lighter_foot_share_boundaries():
    pl, pr = np.array([0.0, 0.1]), np.array([0.0, -0.1])
    assert lighter_foot_share(pl, pl, pr) == ("right", 0.0)
    assert lighter_foot_share(pr, pl, pr) == ("left", 0.0)
    assert lighter_foot_share(np.array([0.3, 0.05]), pl, pr) == ("right", pytest.approx(0.25))
    assert lighter_foot_share(np.array([0.0, -0.05]), pl, pr) == ("left", pytest.approx(0.25))
    assert lighter_foot_share(np.array([0.0, 0.5]), pl, pr) == ("right", 0.0)  # clipped to the segment


def test_double_support_split_in_the_world(talos):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    cl = r.placement(r.foot("left")).translation[:2]
    cr = r.placement(r.foot("right")).translation[:2]
    zmp = cl + 0.3 * (cr - cl)
    f = np.array([10.0, -5.0, 900.0])
    side, w = double_support_split(r, zmp, f)
    assert side == "right"
    np.testing.assert_allclose(r.placement(r.foot(side)).rotation @ w[:3], 0.3 * f, atol=1e-9)
    np.testing.assert_array_equal(w[3:], 0.0)


def test_least_torque_wrenches_hold_the_robot(talos):
    r = talos
    r.update(r.q_nominal, np.zeros(r.nv))
    feet = [PlaneContact(r.foot(s), *r.sole_size, mu=0.7) for s in ("left", "right")]
    for c in feet:
        c.anchor(r)
    ws = least_torque_wrenches(r, feet)
    J = np.vstack([c.terms(r).J for c in feet])
    f = np.concatenate(ws)
    g = pin.computeGeneralizedGravity(r.model, r.model.createData(), r.q_nominal)
    np.testing.assert_allclose(J[:, :6].T @ f, g[:6], atol=1e-6)  # floating-base equilibrium
    # the soles carry the weight, shared by the symmetric feet
    fz = [r.placement(c.frame).rotation[2] @ w[:3] for c, w in zip(feet, ws, strict=True)]
    assert sum(fz) == pytest.approx(r.mass * 9.81, rel=1e-3)
    assert fz[0] == pytest.approx(fz[1], rel=0.05)


def test_least_torque_tables_kept_equal_a_fresh_solve(talos):
    """LeastTorqueWrenches (its contact set's tables kept, the Jacobian rows gathered from the frame
    kernel's buffer, the ramps written where they changed) equals, to the last bit, the solve of
    the contacts' own stacked Jacobians, over steps with the set, the ramps (kept or changed under
    the same set), the state and the robot's torque limits (a new array, then that array changed
    in place) changing."""
    from wbc.motion import forces

    r = talos
    rng = np.random.default_rng(5)
    feet = [PlaneContact(r.foot(s), *r.sole_size, mu=0.7) for s in ("left", "right")]
    hand = PointContact(r.hand("right"), bilateral=True, f_max=80.0)
    targets = forces.LeastTorqueWrenches(r)
    tau_max = r.tau_max
    try:
        for k, (contacts, ramped) in enumerate([(feet, True), (feet, False), (feet, False), (feet, True),
                                                ([*feet, hand], True), ([*feet, hand], True), ([feet[0], hand], False),
                                                (feet, True), (feet, True), (feet, False)]):
            r.update(pin.integrate(r.model, r.q_nominal, 0.05 * rng.standard_normal(r.nv)), np.zeros(r.nv))
            for c in contacts:
                c.ramp = rng.uniform() if ramped else 1.0
            if k == 7:  # other limits: a new array
                r.tau_max = tau_max * rng.uniform(0.5, 1.0, tau_max.size)
            if k == 9:  # and that array changed in place
                r.tau_max[:6] *= 0.8
            spec = np.array([(c.dim, c.ramp, 0.0 if c.bilateral else 3e-4) for c in contacts])
            J = np.concatenate([c.jacobian(r) for c in contacts])
            want = forces._least_torque(J, np.arange(len(J)), r.n_base, r.tau_max, r.g, spec)
            got = np.concatenate(targets(contacts))
            assert got.tobytes() == want.tobytes(), k
    finally:
        r.tau_max = tau_max


def _null_space_minimiser(J, nb, w2, g, reg):
    """The least-torque wrenches by the null-space method in numpy (an independent route):
    f = f_p + N y, f_p a particular solution of J_uᵀ f = g_u, N spanning null(J_uᵀ), y
    minimising the weighted torque cost plus the regularisation over N's span."""
    Ju, Ja = J[:, :nb], J[:, nb:]
    H = (Ja * w2) @ Ja.T + np.diag(reg)
    fp = np.linalg.lstsq(Ju.T, g[:nb], rcond=None)[0]
    N = np.linalg.svd(Ju.T)[2][nb:].T
    y = np.linalg.solve(N.T @ H @ N, N.T @ (Ja @ (w2 * g[nb:]) - H @ fp))
    return fp + N @ y


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("base_cond", [1.0, 1e6])
def test_least_torque_kkt_is_the_constrained_minimiser(seed, base_cond):
    """The compiled KKT solve against the null-space method: on a well-held base (the Schur
    complement's route) and on base columns of condition 1e6 (the Schur complement's condition
    ~1e12, past 1 / SCHUR_MIN_RCOND: the whole system's LU; the KKT matrix's own condition ~1e10
    sets the tolerance)."""
    from wbc.motion.forces import SCHUR_MIN_RCOND, least_torque_kkt

    rng = np.random.default_rng(seed)
    m, nb, nv = 18, 6, 38
    J, g = rng.standard_normal((m, nv)), rng.standard_normal(nv) * 50.0
    U, _, Vt = np.linalg.svd(J[:, :nb], full_matrices=False)
    J[:, :nb] = U @ np.diag(np.geomspace(1.0, 1.0 / base_cond, nb)) @ Vt
    w2, reg = rng.uniform(1e-5, 1e-3, nv - nb), rng.uniform(1e-7, 1e-3, m)
    Ju = J[:, :nb]
    S = Ju.T @ np.linalg.solve((J[:, nb:] * w2) @ J[:, nb:].T + np.diag(reg), Ju)
    assert (np.linalg.cond(S) > 1.0 / SCHUR_MIN_RCOND) == (base_cond > 1.0)  # both routes taken
    f = least_torque_kkt(J, np.arange(m), nb, w2, g, reg)
    # the same rows read from a larger table in another order: the same solve, to the bit
    table, rows = rng.standard_normal((3 * m, nv)), rng.permutation(3 * m)[:m]
    table[rows] = J
    assert least_torque_kkt(table, rows, nb, w2, g, reg).tobytes() == f.tobytes()
    ref = _null_space_minimiser(J, nb, w2, g, reg)
    tol = 1e-9 if base_cond == 1.0 else 1e-5  # the problem's own condition
    np.testing.assert_allclose(f, ref, rtol=tol, atol=tol * np.abs(ref).max())
    np.testing.assert_allclose(Ju.T @ f, g[:nb], atol=1e-9 * np.abs(g).max())


def test_least_torque_wrenches_regularise_by_ramp_and_kind(talos):
    """least_torque_wrenches on a mixed set (a ramped sole, a line, a grasp point) equals the
    null-space minimiser with the docstring's ε_c per row (written out here)."""
    from wbc.contacts import LineContact, PointContact

    r = talos
    rng = np.random.default_rng(4)
    q = pin.randomConfiguration(r.model, -np.ones(r.nq) * 0.3, np.ones(r.nq) * 0.3)
    q[:7] = r.q_nominal[:7]
    r.update(q, rng.standard_normal(r.nv) * 0.1)
    sole = PlaneContact(r.foot("left"), *r.sole_size, mu=0.7)
    line = LineContact(r.foot("right"), r.sole_size[0], mu=0.7)
    grasp = PointContact(r.hand("left"), bilateral=True, f_max=100.0)
    contacts = [sole, line, grasp]
    for c, ramp in zip(contacts, (0.4, 1.0, 1.3), strict=True):  # a ramp past 1 counts as 1
        c.anchor(r)
        c.ramp = ramp
    reg = []
    for c in contacts:
        e = 1e-7 + 1e-3 * (1.0 - min(c.ramp, 1.0))
        extra = {"line": 1e-3, "plane": 3e-4}.get(c.kind, 0.0)
        reg += [e] * 3 + [e + extra] * (c.dim - 3)
    J = np.vstack([c.jacobian(r) for c in contacts])
    ref = _null_space_minimiser(J, r.n_base, r.tau_max ** -2.0, r.g, np.array(reg))
    ws = least_torque_wrenches(r, contacts)
    assert [w.shape for w in ws] == [(6,), (5,), (3,)]
    np.testing.assert_allclose(np.concatenate(ws), ref, rtol=1e-8, atol=1e-8 * np.abs(ref).max())


def test_sliding_friction():
    n = np.array([-1.0, 0.0, 0.0])
    f = sliding_friction(np.array([0.0, 10.0, 0.0]), n, 0.2, 20.0, 0.02)
    assert f[1] < 0 and f[0] == 0 and f[2] == 0
    assert np.linalg.norm(f) == pytest.approx(0.2 * 20.0, rel=1e-5)  # fast: the full μ f_n
    f = sliding_friction(np.array([0.3, 0.02, 0.0]), n, 0.2, 20.0, 0.02)  # the normal part is ignored
    assert np.linalg.norm(f) == pytest.approx(0.2 * 20.0 / math.sqrt(2.0))
    np.testing.assert_array_equal(sliding_friction(np.zeros(3), n, 0.2, 20.0, 0.02), 0.0)


def test_stepped_bound():
    assert stepped_bound(80.0, 1.0, 10) == 80.0
    assert stepped_bound(80.0, 0.55, 10) == pytest.approx(48.0)
    assert stepped_bound(80.0, 0.5, 10) == pytest.approx(40.0)  # on a level: not the next one
    assert stepped_bound(80.0, 0.0, 10) == pytest.approx(80.0 * 0.2 / 10)


# ---------------------------------------------------------------------- ladder
@pytest.fixture(scope="module")
def ladder_plan():
    ladder = Ladder((0.05, 0.0, 0.0), 10, rung_spacing=0.22, rung_radius=0.02, width=0.6, incline=0.5)
    geo = LadderGeometry(ladder, 0.02, 0.08, 0.085, 0.2, -0.03)
    plan = ClimbPlan(geo, np.array([0.01, 0.0, 0.87]), com_height=0.88, com_side=0.085, com_rise_ds=0.05,
                     hand_rung0=5, target_rung=2, t_settle=0.5, transition=0.3, t_com_shift=1.0, t_com_centre=0.8,
                     t_swing=(0.35, 0.6, 0.35, 0.3), t_hand=(0.5, 0.4, 0.3))
    return ladder, geo, plan


def test_ladder_geometry(ladder_plan):
    ladder, geo, _ = ladder_plan
    top = geo.rung_top(2)
    np.testing.assert_allclose(top, ladder.rung_position(2) + [0.0, 0.0, 0.02])
    np.testing.assert_allclose(geo.sole_target("left", 2), [top[0] - 0.08, 0.085, top[2]])
    np.testing.assert_allclose(geo.sole_target("right", -1), [0.0, -0.085, 0.0])
    np.testing.assert_allclose(geo.hand_target("right", 5), ladder.rung_position(5) + [0.0, -0.2, 0.0])
    assert geo.level_z(-1) == 0.0 and geo.level_z(1) == pytest.approx(geo.rung_top(1)[2])
    assert geo.support_x(1) == pytest.approx(ladder.rung_position(1)[0] - 0.03)


def test_climb_plan_continuity(ladder_plan):
    _, geo, plan = ladder_plan
    T = plan.transition
    for s in ("left", "right"):
        holds, swings = plan.foot_holds[s], plan.foot_swings[s]
        assert [h.index for h in holds] == [-1, 0, 1, 2]
        for h0, h1, sw in zip(holds[:-1], holds[1:], swings, strict=True):
            # the swing starts where the old hold ends, ends where the new one is made
            assert sw.t0 == h0.brk and sw.t1 == pytest.approx(h1.make) and sw.t0 < sw.t_approach < sw.t1
            p0, v0, _ = sw.traj(sw.t0)
            p1, v1, _ = sw.traj(sw.t1)
            np.testing.assert_allclose(p0, geo.sole_target(s, h0.index))
            np.testing.assert_allclose(p1, geo.sole_target(s, h1.index) - [0.0, 0.0, 0.004])
            assert np.allclose(v0, 0.0) and np.allclose(v1, 0.0)
            # continuous inside: no jump between neighbouring samples
            ts = np.linspace(sw.t0, sw.t1, 400)
            ps = np.array([sw.traj(t)[0] for t in ts])
            assert np.max(np.linalg.norm(np.diff(ps, axis=0), axis=1)) < 0.005
        hh = plan.hand_holds[s]
        assert [h.index for h in hh] == [5, 6, 7, 8]
        for h0, h1, sw in zip(hh[:-1], hh[1:], plan.hand_swings[s], strict=True):
            np.testing.assert_allclose(sw.traj(sw.t0)[0], geo.hand_target(s, h0.index))
            np.testing.assert_allclose(sw.traj(sw.t1)[0], geo.hand_target(s, h1.index))
            assert h1.make == sw.t1 and sw.t0 == h0.brk
    assert ClimbPlan.holding(plan.foot_holds["left"], 0.0).index == -1
    sw = plan.foot_swings["right"][0]
    assert ClimbPlan.holding(plan.foot_holds["right"], 0.5 * (sw.t0 + sw.t1)) is None
    assert ClimbPlan.moving(plan.foot_swings["right"], 0.5 * (sw.t0 + sw.t1)) is sw
    # the CoM: from com0, ends over the final rung line at the CoM height, at rest
    c = plan.com_traj
    np.testing.assert_allclose(c(0.0)[0], [0.01, 0.0, 0.87])
    p, v, _ = c(plan.t_end + 1.0)
    np.testing.assert_allclose(p, [geo.support_x(2), 0.0, geo.level_z(2) + 0.88], atol=1e-12)
    assert np.allclose(v, 0.0)
    assert plan.final_hand_rung == 8 and plan.t_end > plan.hand_holds["left"][-1].make + T - 1e-9


# ---------------------------------------------------------------------- gait
def test_active_window_equals_the_plan_scans(ladder_plan):
    """The span-cached lookups give ClimbPlan.holding / moving at every time of a grid over the
    plan, visited forward, then in a shuffled order (a span left in either direction), and at
    every window boundary and just before it."""
    _, _, plan = ladder_plan
    rng = np.random.default_rng(3)
    for s in ("left", "right"):
        cases = [(plan.foot_holds[s], ClimbPlan.holding, [(h.make, h.brk, h) for h in plan.foot_holds[s]]),
                 (plan.hand_holds[s], ClimbPlan.holding, [(h.make, h.brk, h) for h in plan.hand_holds[s]]),
                 (plan.foot_swings[s], ClimbPlan.moving, [(x.t0, x.t1, x) for x in plan.foot_swings[s]]),
                 (plan.hand_swings[s], ClimbPlan.moving, [(x.t0, x.t1, x) for x in plan.hand_swings[s]])]
        for items, scan, windows in cases:
            look = ActiveWindow(windows)
            edges = [b for t0, t1, _ in windows for b in (t0, t1) if np.isfinite(b)]
            grid = np.arange(-0.5, plan.t_end + 1.0, 1e-3)
            ts = [*grid, *rng.permutation(grid)[:3000], *edges, *(np.nextafter(b, -np.inf) for b in edges)]
            found = 0
            for t in ts:
                want = scan(items, float(t))
                assert look(float(t)) is want, (s, t)
                found += want is not None
            assert 0 < found < len(ts)  # both answers were asked


def test_active_windows_equal_the_plan_scans_and_keep_their_tuple(ladder_plan):
    """Every limb's windows at once: at every time of a grid over the plan (forward, then
    shuffled: spans left in either direction) and at every window boundary and just before it,
    the tuple holds ClimbPlan.holding / moving of each limb, and it is the same object as the
    last answer exactly when every item is the same."""
    _, _, plan = ladder_plan
    rng = np.random.default_rng(4)
    cases = []
    for s in ("left", "right"):
        cases += [(plan.foot_holds[s], ClimbPlan.holding, [(h.make, h.brk, h) for h in plan.foot_holds[s]]),
                  (plan.foot_swings[s], ClimbPlan.moving, [(x.t0, x.t1, x) for x in plan.foot_swings[s]]),
                  (plan.hand_holds[s], ClimbPlan.holding, [(h.make, h.brk, h) for h in plan.hand_holds[s]]),
                  (plan.hand_swings[s], ClimbPlan.moving, [(x.t0, x.t1, x) for x in plan.hand_swings[s]])]
    look = ActiveWindows([ActiveWindow(windows) for _, _, windows in cases])
    edges = [b for _, _, windows in cases for t0, t1, _ in windows for b in (t0, t1) if np.isfinite(b)]
    grid = np.arange(-0.5, plan.t_end + 1.0, 1e-3)
    ts = [*grid, *rng.permutation(grid)[:3000], *edges, *(np.nextafter(b, -np.inf) for b in edges)]
    last, kept, changed = None, 0, 0
    for t in ts:
        now = look(float(t))
        want = tuple(scan(items, float(t)) for items, scan, _ in cases)
        assert len(now) == len(want) and all(a is b for a, b in zip(now, want, strict=True)), t
        same = last is not None and all(a is b for a, b in zip(now, last, strict=True))
        assert (now is last) == same, t
        kept += same
        changed += not same
        last = now
    assert kept > 0 and changed > 20  # both answers were asked


def test_side_step_plan():
    fl, fr = np.array([0.3, 0.1, 0.0]), np.array([0.3, -0.1, 0.0])
    plan = side_step_plan(2, 0.1, 0.7, 0.3, fl, fr, 10.0, 0.8, 0.7, lead="left")
    assert [st.side for st in plan.steps] == ["left", "right", "left", "right"]
    np.testing.assert_allclose(plan.steps[-2].position, fl + [0.0, 0.2, 0.0])
    np.testing.assert_allclose(plan.final_right, fr + [0.0, 0.2, 0.0])
    assert plan.t_begin == 10.0 and plan.steps[0].t_start == pytest.approx(10.8)
    assert [st.t_end - st.t_start for st in plan.steps] == pytest.approx([0.7] * 4)
    gaps = [b.t_start - a.t_end for a, b in zip(plan.steps[:-1], plan.steps[1:], strict=True)]
    assert gaps == pytest.approx([0.3] * 3) and plan.t_final == pytest.approx(plan.steps[-1].t_end + 0.7)
    right_first = side_step_plan(1, -0.1, 0.7, 0.3, fl, fr, 0.0, 0.8, 0.7, lead="right")
    assert [st.side for st in right_first.steps] == ["right", "left"]
    with pytest.raises(ConfigError, match="left"):
        side_step_plan(1, 0.1, 0.7, 0.3, fl, fr, 0.0, 0.8, 0.7, lead="up")


def test_follow_footsteps_swings_to_the_foothold(talos):
    talos.update(talos.q_nominal, np.zeros(talos.nv))
    b = HumanoidBehaviour(talos)
    sl, sr = b.sole0["left"].translation, b.sole0["right"].translation
    plan = FootstepPlan.straight(2, 0.1, float(sl[1] - sr[1]), 0.6, 0.2, start_left=sl, start_right=sr,
                                 t_ds_initial=0.5, t_ds_final=0.5)
    st = plan.steps[0]
    ph = b.follow_footsteps(plan, 0.2, np.eye(3), height=0.05)
    assert ph.swing is None and not any(t.active for t in b.foot_tasks.values())
    t = st.t_start + 0.25
    ph = b.follow_footsteps(plan, t, np.eye(3), height=0.05, depth=0.01)
    task = b.foot_tasks[st.side]
    assert ph.swing == st.side and task.active and not b.foot_tasks["left"].active
    target = np.array(st.position) - [0.0, 0.0, 0.01]
    ref = swing_trajectory(sr, target, st.t_start, st.duration, 0.05)
    np.testing.assert_allclose(task.ref.translation, ref(t)[0], atol=1e-12)
    np.testing.assert_allclose(task.ref_twist[:3], ref(t)[1], atol=1e-12)
    np.testing.assert_allclose(task.ref.rotation, np.eye(3))
    # the same swing is kept over the step (lift-off place read once), then released
    b.follow_footsteps(plan, st.t_end - 1e-6, np.eye(3), height=0.05, depth=0.01)
    np.testing.assert_allclose(task.ref.translation, target, atol=1e-6)
    assert task.kp[0] == pytest.approx(b.approach_kp, rel=1e-3)  # compliant at touch-down
    b.follow_footsteps(plan, st.t_end + 0.05, np.eye(3), height=0.05)
    assert not task.active


# ---------------------------------------------------------------------- jump, pose
def test_lean_polynomial_derivatives():
    coef = np.array([-1.2, 3.0, -20.0])
    th = lambda dz: lean_at(coef, dz, 0.0, 0.0)[0]  # noqa: E731
    dz = lambda t: -0.05 * math.sin(3.0 * t)  # noqa: E731
    t, h = 0.4, 1e-5
    vz, az = -0.15 * math.cos(3.0 * t), 0.45 * math.sin(3.0 * t)
    th0, dth, ddth = lean_at(coef, dz(t), vz, az)
    assert th0 == pytest.approx(th(dz(t)))
    assert dth == pytest.approx((th(dz(t + h)) - th(dz(t - h))) / (2 * h), rel=1e-6)
    assert ddth == pytest.approx((th(dz(t + h)) - 2 * th0 + th(dz(t - h))) / h**2, rel=1e-4)
    np.testing.assert_allclose(rot_y(0.3), pin.rpy.rpyToMatrix(0.0, 0.3, 0.0), atol=1e-15)


def test_pose_min_jerk_ends_and_twist():
    R0, R1 = np.eye(3), pin.rpy.rpyToMatrix(0.2, -0.4, 0.5)
    traj = PoseMinJerk(np.zeros(3), R0, np.array([0.1, 0.2, 0.3]), R1, 1.0, 2.0)
    p, R, v, a = traj(1.0)
    np.testing.assert_allclose(R, R0, atol=1e-15)
    assert np.allclose(v, 0.0) and np.allclose(a, 0.0)
    p, R, v, _ = traj(3.0)
    np.testing.assert_allclose(p, [0.1, 0.2, 0.3], atol=1e-15)
    np.testing.assert_allclose(R, R1, atol=1e-12)
    t, h = 1.7, 1e-6
    _, R, v, a = traj(t)
    w_fd = pin.log3(traj(t + h)[1] @ traj(t - h)[1].T) / (2 * h)  # world angular velocity
    np.testing.assert_allclose(v[3:], w_fd, atol=1e-6)
    np.testing.assert_allclose(v[:3], (traj(t + h)[0] - traj(t - h)[0]) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(a[3:], (traj(t + h)[2][3:] - traj(t - h)[2][3:]) / (2 * h), atol=1e-5)


# ---------------------------------------------------------------------- measure
def test_runs_and_path_length():
    m = np.array([0, 1, 1, 0, 1, 1, 1, 0, 0, 1], dtype=bool)
    assert runs(m) == [(1, 3), (4, 7), (9, 10)]
    assert longest_run(m) == 3 and longest_run(np.zeros(4, bool)) == 0 and runs(np.zeros(0, bool)) == []
    s = np.linspace(0.0, 1.0, 101)
    line = np.column_stack([s, 2.0 * s])
    assert path_length(line, 10) == pytest.approx(math.sqrt(5.0))
    assert path_length(line[:96], 10) == pytest.approx(0.95 * math.sqrt(5.0))  # the last sample kept
    wiggle = line + np.column_stack([np.zeros(101), 1e-3 * (-1.0) ** np.arange(101)])
    assert path_length(wiggle, 10) == pytest.approx(math.sqrt(5.0), abs=1e-3)  # vibration ignored
    assert path_length(line[:1], 10) == 0.0


# ---------------------------------------------------------------------- tags
def test_quick_tag_names_the_quick_benchmark():
    assert behaviours_tagged("quick") == sorted(
        ["stand", "walk", "one_foot", "jump", "climb_ladder", "wipe_window"])
    assert behaviours_tagged("locomotion") == ["walk", "wipe_window"]
    with pytest.raises(UnknownNameError, match="quick"):
        behaviours_tagged("quik")
