"""Tests of wbc.trajectories against independent computations (closed forms, finite differences, physics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wbc.errors import ConfigError
from wbc.trajectories import (
    ContactPhase,
    Footstep,
    FootstepPlan,
    JumpProfile,
    MinJerk,
    PiecewiseMinJerk,
    ZmpPreviewCoM,
    min_jerk,
    swing_trajectory,
)

G = 9.81


def _central(f, t: float, h: float = 1e-5):
    """Central differences of a (pos, vel, acc) callable: returns (d pos/dt, d vel/dt)."""
    p1, v1, _ = f(t + h)
    p0, v0, _ = f(t - h)
    return (np.asarray(p1) - np.asarray(p0)) / (2 * h), (np.asarray(v1) - np.asarray(v0)) / (2 * h)


def _assert_fd_consistent(f, times, vel_tol: float = 1e-6, acc_tol: float = 1e-4) -> None:
    for t in times:
        _, v, a = f(t)
        dp, dv = _central(f, t)
        np.testing.assert_allclose(v, dp, atol=vel_tol, rtol=1e-6, err_msg=f"vel at t={t}")
        np.testing.assert_allclose(a, dv, atol=acc_tol, rtol=1e-5, err_msg=f"acc at t={t}")


# ----------------------------------------------------------------------------------------------- min-jerk


def test_min_jerk_boundaries_and_closed_form_extrema() -> None:
    p0, p1, t0, T = np.array([0.1, -0.2, 0.3]), np.array([0.5, 0.4, -0.1]), 0.7, 1.3
    traj = MinJerk(p0, p1, t0, T)
    for t, p_expect in ((t0, p0), (t0 + T, p1), (t0 - 5.0, p0), (t0 + T + 5.0, p1)):
        p, v, a = traj(t)
        np.testing.assert_allclose(p, p_expect, atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-12)
    # Flash-Hogan closed forms: midpoint at half way with peak velocity 15/8 * delta / T; peak acceleration
    # 10/sqrt(3) * delta / T^2 at s = 1/2 - sqrt(3)/6.
    p, v, a = traj(t0 + 0.5 * T)
    np.testing.assert_allclose(p, 0.5 * (p0 + p1), atol=1e-12)
    np.testing.assert_allclose(v, 1.875 * (p1 - p0) / T, atol=1e-12)
    np.testing.assert_allclose(a, 0.0, atol=1e-12)
    _, _, a = traj(t0 + (0.5 - math.sqrt(3) / 6) * T)
    np.testing.assert_allclose(a, 10 / math.sqrt(3) * (p1 - p0) / T**2, rtol=1e-10)
    assert traj.t_end == pytest.approx(t0 + T)


def test_min_jerk_scalar_shape_and_helper() -> None:
    traj = MinJerk(1.0, 3.0, 0.0, 2.0)
    p, v, a = traj(0.5)
    assert np.shape(p) == () and np.shape(v) == () and np.shape(a) == ()
    s = 0.25
    assert float(p) == pytest.approx(float(min_jerk(1.0, 3.0, s)))
    assert float(min_jerk(1.0, 3.0, s)) == pytest.approx(1.0 + 2.0 * (10 * s**3 - 15 * s**4 + 6 * s**5))
    assert float(min_jerk(1.0, 3.0, 2.0)) == pytest.approx(3.0)


def test_min_jerk_finite_differences() -> None:
    rng = np.random.default_rng(0)
    traj = MinJerk(rng.normal(size=4), rng.normal(size=4), 0.2, 0.9)
    _assert_fd_consistent(traj, rng.uniform(0.2, 1.1, size=25))


def test_piecewise_min_jerk_waypoints_and_derivatives() -> None:
    times = [0.0, 0.5, 1.5, 2.0]
    pts = np.array([[0.0, 0.0], [1.0, -1.0], [1.5, 2.0], [0.0, 0.0]])
    traj = PiecewiseMinJerk(times, pts)
    for t, p_expect in zip(times, pts, strict=True):
        p, v, a = traj(t)
        np.testing.assert_allclose(p, p_expect, atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-12)
    np.testing.assert_allclose(traj(-1.0)[0], pts[0])
    np.testing.assert_allclose(traj(9.0)[0], pts[-1])
    # each segment is an independent min-jerk
    seg = MinJerk(pts[1], pts[2], 0.5, 1.0)
    for t in (0.6, 1.0, 1.37):
        for got, want in zip(traj(t), seg(t), strict=True):
            np.testing.assert_allclose(got, want, atol=1e-12)
    rng = np.random.default_rng(1)
    _assert_fd_consistent(traj, rng.uniform(0.0, 2.0, size=25))


@pytest.mark.parametrize("make", [
    lambda: MinJerk([0.1, -0.2, 0.9], [0.3, 0.25, 0.8], 0.4, 1.3),
    lambda: MinJerk(np.zeros((2, 2)), np.ones((2, 2)), 0.0, 1.0),  # not a vector: the default copy
    lambda: PiecewiseMinJerk([0.0, 0.5, 1.5, 2.0], [[0.0, 0.0, 0.8], [1.0, -1.0, 0.9], [1.5, 2.0, 0.7],
                                                   [0.0, 0.0, 0.8]]),
    lambda: swing_trajectory([0.0, 0.1, 0.0], [0.3, 0.1, 0.05], 0.2, 0.8, 0.06),  # its floats written
])
def test_sample_into_writes_the_call_in_place(make) -> None:
    """sample_into writes exactly traj(t) (to the bit: the same IEEE products and sums) into the
    caller's arrays, the arrays themselves (no new ones), before, inside and after the span."""
    traj = make()
    shape = traj(0.0)[0].shape
    out = [np.full(shape, np.nan) for _ in range(3)]
    held = [id(x) for x in out]
    for t in (-0.5, 0.0, 0.3, 0.77, 1.0, 1.49, 1.9, 2.5):
        traj.sample_into(t, *out)
        assert [id(x) for x in out] == held
        for got, want in zip(out, traj(t), strict=True):
            assert got.tobytes() == np.asarray(want, dtype=float).tobytes(), t


def test_piecewise_sample_into_strided_and_other_sizes() -> None:
    """The compiled sample_into of vector waypoints writes traj(t) to the bit into strided views
    too (a task's [linear; angular] halves), and leaves outputs of another size to the default
    copy (which refuses them) without writing past them."""
    traj = PiecewiseMinJerk([0.0, 0.5, 1.5, 2.0], [[0.0, 0.0, 0.8], [1.0, -1.0, 0.9], [1.5, 2.0, 0.7],
                                                   [0.0, 0.0, 0.8]])
    blocks = [np.full(7, np.nan) for _ in range(3)]
    out = [b[1::2] for b in blocks]  # (3,) views, stride 2
    for t in (-0.5, 0.0, 0.3, 0.5, 0.77, 1.49, 1.5, 1.9, 2.0, 2.5):
        traj.sample_into(t, *out)
        for got, want in zip(out, traj(t), strict=True):
            assert got.tobytes() == want.tobytes(), t
        assert all(np.isnan(b[0::2]).all() for b in blocks)  # nothing written between the entries
    short = [np.full(2, np.nan) for _ in range(3)]
    with pytest.raises(ValueError):
        traj.sample_into(0.3, *short)
    assert all(np.isnan(x).all() for x in short)


# ---------------------------------------------------------------------------------------------- swing foot


def test_swing_apex_endpoints_and_derivatives() -> None:
    p0, p1, t0, T, h = np.array([0.0, -0.1, 0.0]), np.array([0.4, -0.12, 0.05]), 1.0, 0.8, 0.08
    sw = swing_trajectory(p0, p1, t0, T, h)
    ts = np.linspace(t0 - 0.1, t0 + T + 0.1, 4001)
    z = np.array([sw(t)[0][2] for t in ts])
    assert z.max() == pytest.approx(0.05 + h, abs=1e-9)
    assert ts[z.argmax()] == pytest.approx(t0 + T / 2, abs=1e-3)
    assert z.min() >= -1e-12
    for t, p_expect in ((t0, p0), (t0 + T, p1)):
        p, v, a = sw(t)
        np.testing.assert_allclose(p, p_expect, atol=1e-12)
        np.testing.assert_allclose(v, 0.0, atol=1e-12)
        np.testing.assert_allclose(a, 0.0, atol=1e-12)
    p, v, _ = sw(t0 + T / 2)
    np.testing.assert_allclose(p[:2], 0.5 * (p0[:2] + p1[:2]), atol=1e-12)
    assert v[2] == pytest.approx(0.0, abs=1e-12)
    rng = np.random.default_rng(2)
    _assert_fd_consistent(sw, rng.uniform(t0, t0 + T, size=30))


# ------------------------------------------------------------------------------------------- footstep plan


def test_straight_plan_alternation_positions_and_timing() -> None:
    n, L, W, t_ss, t_ds = 4, 0.2, 0.2, 0.8, 0.2
    plan = FootstepPlan.straight(n, L, W, t_ss, t_ds, first_side="right", t0=0.5, t_ds_initial=1.0,
                                 t_ds_final=0.6)
    assert len(plan.steps) == n + 1
    sides = [s.side for s in plan.steps]
    assert sides == ["right", "left", "right", "left", "right"]
    xs = [s.position[0] for s in plan.steps]
    np.testing.assert_allclose(xs, [0.2, 0.4, 0.6, 0.8, 0.8])
    for s in plan.steps:
        assert s.position[1] == pytest.approx(W / 2 if s.side == "left" else -W / 2)
        assert s.duration == pytest.approx(t_ss)
    np.testing.assert_allclose(plan.final_left, [0.8, 0.1, 0.0])
    np.testing.assert_allclose(plan.final_right, [0.8, -0.1, 0.0])
    assert plan.steps[0].t_start == pytest.approx(1.5)
    for a, b in zip(plan.steps[:-1], plan.steps[1:], strict=True):
        assert b.t_start - a.t_end == pytest.approx(t_ds)
    assert plan.t_begin == 0.5
    assert plan.t_final == pytest.approx(plan.steps[-1].t_end + 0.6)
    np.testing.assert_allclose(plan.swing_origin(0), [0.0, -0.1, 0.0])
    np.testing.assert_allclose(plan.swing_origin(2), plan.steps[0].position)


def test_left_first_and_custom_start() -> None:
    plan = FootstepPlan.straight(2, 0.3, 0.24, 0.7, 0.1, first_side="left", start_left=(1.0, 0.5, 0.1),
                                 start_right=(1.0, 0.2, 0.1))
    assert [s.side for s in plan.steps] == ["left", "right", "left"]
    np.testing.assert_allclose(plan.steps[0].position, [1.3, 0.35 + 0.12, 0.1])
    np.testing.assert_allclose(plan.steps[1].position, [1.6, 0.35 - 0.12, 0.1])
    np.testing.assert_allclose(plan.steps[2].position, [1.6, 0.35 + 0.12, 0.1])


def test_contact_sequence_covers_time_without_gaps() -> None:
    plan = FootstepPlan.straight(3, 0.25, 0.2, 0.7, 0.15)
    seq = plan.contact_sequence()
    assert seq[0][0] == plan.t_begin and seq[-1][1] == pytest.approx(plan.t_final)
    for (_, e0, _), (s1, _, _) in zip(seq[:-1], seq[1:], strict=True):
        assert s1 == e0
    assert all(e > s for s, e, _ in seq)
    supports = [sup for _, _, sup in seq]
    # first swing is the right foot, so the left foot supports first
    assert supports == ["both", "left", "both", "right", "both", "left", "both", "right", "both"]
    swings = [st.side for st in plan.steps]
    for i, (s, e, sup) in enumerate(seq):
        ph = plan.phase(0.5 * (s + e))
        assert isinstance(ph, ContactPhase)
        assert (ph.support, ph.t_start, ph.t_end) == (sup, s, e)
        if sup == "both":
            assert ph.swing is None and ph.step_index is None
        else:
            assert ph.step_index is not None
            assert ph.swing == swings[ph.step_index] and ph.swing != sup
            assert (s, e) == (plan.steps[ph.step_index].t_start, plan.steps[ph.step_index].t_end)
        assert plan.phase(s).t_start == s, f"interval {i} start belongs to that interval"
    assert plan.phase(plan.t_begin - 1.0).support == "both"
    assert plan.phase(plan.t_final + 1.0).support == "both"


def test_general_plan_from_list() -> None:
    steps = [Footstep("left", np.array((0.3, 0.1, 0.0)), 0.1, 1.0, 1.5),
             Footstep("left", np.array((0.5, 0.12, 0.0)), 0.2, 2.0, 2.4),
             Footstep("right", np.array((0.5, -0.1, 0.0)), 0.0, 2.4, 3.0)]
    plan = FootstepPlan(steps, (0.0, 0.1, 0.0), (0.0, -0.1, 0.0), t_begin=0.0, t_final=4.0, zmp_blend="linear")
    assert [p[2] for p in plan.contact_sequence()] == ["both", "right", "both", "right", "left", "both"]
    assert plan.phase(2.7).swing == "right" and plan.phase(2.7).step_index == 2
    np.testing.assert_allclose(plan.swing_origin(1), steps[0].position)
    np.testing.assert_allclose(plan.zmp_reference(0.0), [0.0, 0.0])
    np.testing.assert_allclose(plan.zmp_reference(0.5), [0.0, -0.05])   # linear transfer half way
    np.testing.assert_allclose(plan.zmp_reference(1.2), [0.0, -0.1])
    np.testing.assert_allclose(plan.zmp_reference(2.7), [0.5, 0.12])
    np.testing.assert_allclose(plan.zmp_reference(4.0), [0.5, 0.01])
    np.testing.assert_allclose(plan.zmp_reference(9.0), [0.5, 0.01])
    sw = plan.swing_for_step(1, 0.05)
    np.testing.assert_allclose(sw(2.0)[0], steps[0].position, atol=1e-12)
    np.testing.assert_allclose(sw(2.4)[0], steps[1].position, atol=1e-12)
    overlapping = Footstep("right", np.array((0.3, -0.1, 0.0)), 0.0, 1.4, 1.8)   # lifts off before 1.5
    with pytest.raises(ConfigError, match="footstep 1"):
        FootstepPlan([steps[0], overlapping], (0, 0.1, 0), (0, -0.1, 0))


def test_zmp_reference_support_and_midpoints() -> None:
    plan = FootstepPlan.straight(4, 0.2, 0.2, 0.8, 0.2)
    np.testing.assert_allclose(plan.zmp_reference(plan.t_begin), [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(plan.zmp_reference(plan.t_final), [0.8, 0.0], atol=1e-12)
    feet = {"left": plan.initial_left, "right": plan.initial_right}
    for st in plan.steps:
        support = "left" if st.side == "right" else "right"
        for t in np.linspace(st.t_start, st.t_end, 7, endpoint=False):
            np.testing.assert_allclose(plan.zmp_reference(t), feet[support][:2], atol=1e-12)
        feet[st.side] = st.position
    ts = np.linspace(plan.t_begin - 1, plan.t_final + 1, 2001)
    vec = plan.zmp_reference(ts)
    assert vec.shape == (ts.size, 2)
    for i in range(0, ts.size, 37):   # scalar fast path agrees with the vectorised path
        np.testing.assert_allclose(plan.zmp_reference(float(ts[i])), vec[i], atol=1e-15)
    assert np.abs(np.diff(vec, axis=0)).max() < 0.01      # continuous (min-jerk transfer)


# --------------------------------------------------------------------------------------- ZMP preview control


@pytest.mark.parametrize("dt", [0.005, 0.001])
def test_zmp_preview_tracks_reference(dt: float) -> None:
    h = 0.8
    plan = FootstepPlan.straight(4, 0.2, 0.2, 0.8, 0.2)
    com = ZmpPreviewCoM(plan, h, dt)
    ts = np.arange(plan.t_begin, plan.t_final, 0.001)
    states = [com(t) for t in ts]
    zmp = np.array([p - (h / G) * a for p, _, a in states])      # cart-table ZMP from the CoM output
    err = np.linalg.norm(zmp - plan.zmp_reference(ts), axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.01
    feet = {"left": plan.initial_left, "right": plan.initial_right}
    for st in plan.steps:
        support = feet["left" if st.side == "right" else "right"]
        mid = (ts > st.t_start + 0.25 * st.duration) & (ts < st.t_end - 0.25 * st.duration)
        assert mid.sum() > 100
        assert np.abs(zmp[mid] - support[:2]).max() < 0.05
        feet[st.side] = st.position
    np.testing.assert_allclose(com(plan.t_begin)[0], [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(com(plan.t_begin)[1], [0.0, 0.0], atol=1e-12)
    p_end, v_end, _ = com(plan.t_final + 10.0)
    np.testing.assert_allclose(p_end, 0.5 * (plan.final_left[:2] + plan.final_right[:2]), atol=2e-3)
    np.testing.assert_allclose(v_end, 0.0, atol=2e-3)
    # stored arrays are consistent with the cart-table model and with the evaluator
    np.testing.assert_allclose(com.zmp, com.com_pos - (h / G) * com.com_acc, atol=1e-12)
    np.testing.assert_allclose(com.zmp_at(com.times[40]), com.zmp[40], atol=1e-12)
    assert com.times[0] == plan.t_begin and com.times[-1] >= plan.t_final


def test_zmp_preview_derivatives_callable_and_com0() -> None:
    def ramp(t: float) -> np.ndarray:
        return np.array([0.1 * min(max(t - 1.0, 0.0), 1.0), -0.05 * min(max(t - 1.5, 0.0), 1.0)])

    com = ZmpPreviewCoM(ramp, 0.7, 0.005, t_start=0.0, t_end=4.0, com0=(0.01, 0.0), g=G)
    np.testing.assert_allclose(com(0.0)[0], [0.01, 0.0])
    rng = np.random.default_rng(3)
    _assert_fd_consistent(com, rng.uniform(0.0, 4.0, size=30), vel_tol=1e-6, acc_tol=1e-3)
    np.testing.assert_allclose(com(10.0)[0], [0.1, -0.05], atol=2e-3)
    with pytest.raises(ConfigError, match="t_start"):
        ZmpPreviewCoM(ramp, 0.7, 0.005)


# ------------------------------------------------------------------------------------------------------ jump


def _jump() -> JumpProfile:
    return JumpProfile(0.9, 0.2, 0.6, 0.3, 2.0, t0=0.5, landing_depth=0.15, t_land_absorb=0.15, t_recover=0.7)


def test_jump_phases_and_flight_time() -> None:
    j = _jump()
    assert j.flight_time == pytest.approx(2 * 2.0 / G)
    assert j.t_takeoff == pytest.approx(0.5 + 0.6 + 0.3)
    assert j.t_touchdown == pytest.approx(j.t_takeoff + 2 * 2.0 / G)
    z, v, a = j(j.t_takeoff)
    assert (z, v, a) == pytest.approx((0.9, 2.0, -G))
    z_apex, v_apex, _ = j(j.t_takeoff + 2.0 / G)
    assert z_apex == pytest.approx(0.9 + 2.0**2 / (2 * G)) and v_apex == pytest.approx(0.0, abs=1e-12)
    z, v, _ = j(j.t_touchdown)
    assert (z, v) == pytest.approx((0.9, -2.0))
    assert j(j.t_touchdown + 0.15)[:2] == pytest.approx((0.75, 0.0), abs=1e-12)
    assert j(j.t0 + 0.6)[:2] == pytest.approx((0.7, 0.0), abs=1e-12)
    assert j(100.0) == pytest.approx((0.9, 0.0, 0.0)) and j(-100.0) == pytest.approx((0.9, 0.0, 0.0))
    names = [j.phase(t) for t in (0.0, 0.8, 1.3, j.t_takeoff + 0.1, j.t_touchdown + 0.05, j.t_touchdown + 0.5,
                                  j.t_end + 0.1)]
    assert names == ["stand", "squat", "push", "flight", "landing", "recover", "stand"]
    ts = np.linspace(j.t_takeoff, j.t_touchdown, 50)[1:-1]
    assert all(j(t)[2] == pytest.approx(-G) for t in ts)


def test_jump_continuity_and_finite_differences() -> None:
    j = _jump()
    eps = 1e-9
    for b in j.boundaries:
        lo, hi = j(b - eps), j(b + eps)
        assert hi[0] == pytest.approx(lo[0], abs=1e-6), f"position jump at {b}"
        assert hi[1] == pytest.approx(lo[1], abs=1e-6), f"velocity jump at {b}"
        assert hi[2] == pytest.approx(lo[2], abs=1e-5), f"acceleration jump at {b}"
    rng = np.random.default_rng(4)
    _assert_fd_consistent(j, rng.uniform(0.0, j.t_end + 0.5, size=60), acc_tol=1e-3)


def test_jump_uneven_touchdown() -> None:
    j = JumpProfile(0.9, 0.2, 0.6, 0.3, 1.5, z_takeoff=0.95, z_touchdown=0.85)
    T = j.flight_time
    assert 0.95 + 1.5 * T - 0.5 * G * T**2 == pytest.approx(0.85)
    assert j(j.t_touchdown)[0] == pytest.approx(0.85)
    with pytest.raises(ConfigError, match="apex"):
        JumpProfile(0.9, 0.2, 0.6, 0.3, 0.5, z_touchdown=1.2)


# ------------------------------------------------------------------------------------------------ bad input


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: MinJerk(0.0, 1.0, 0.0, -1.0), "duration"),
        (lambda: MinJerk(0.0, 1.0, 0.0, 0.0), "duration"),
        (lambda: MinJerk([0.0, 1.0], [1.0], 0.0, 1.0), "shape"),
        (lambda: PiecewiseMinJerk([0.0, 1.0, 1.0], [0.0, 1.0, 2.0]), "increasing"),
        (lambda: swing_trajectory((0, 0, 0), (0.2, 0, 0), 0.0, 0.5, 0.0), "height"),
        (lambda: swing_trajectory((0, 0, 0), (0.2, 0, 0), 0.0, 0.5, -0.1), "height"),
        (lambda: swing_trajectory((0, 0, 0), (0.2, 0, 0), 0.0, -0.5, 0.1), "duration"),
        (lambda: FootstepPlan.straight(0, 0.2, 0.2, 0.8, 0.2), "n_steps"),
        (lambda: FootstepPlan.straight(2, 0.2, 0.2, -0.8, 0.2), "t_ss"),
        (lambda: FootstepPlan.straight(2, 0.2, 0.2, 0.8, 0.2, zmp_blend="cubic"), "linear"),
        (lambda: FootstepPlan([], (0, 0.1, 0), (0, -0.1, 0)), "at least one"),
        (lambda: Footstep("left", np.array((0, 0, 0)), 0.0, 1.0, 0.5), "t_end"),
        (lambda: ZmpPreviewCoM(FootstepPlan.straight(1, 0.2, 0.2, 0.8, 0.2), -0.8, 0.005), "com_height"),
        (lambda: JumpProfile(0.9, 0.2, 0.6, 0.3, -1.0), "takeoff_velocity"),
    ],
)
def test_bad_input_raises_config_error(make, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        make()


@pytest.mark.parametrize(
    "make",
    [lambda: Footstep("middle", np.array((0, 0, 0)), 0.0, 0.0, 1.0),
     lambda: FootstepPlan.straight(2, 0.2, 0.2, 0.8, 0.2, first_side="both")],
)
def test_unknown_side_names_valid_choices(make) -> None:
    with pytest.raises(ConfigError) as info:
        make()
    assert "'left'" in str(info.value) and "'right'" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_zmp_preview_sample_is_the_call_as_floats() -> None:
    """sample(t) gives traj(t)'s numbers to the last bit, and zmp_of one axis's floats its entry."""
    com = ZmpPreviewCoM(FootstepPlan.straight(2, 0.2, 0.2, 0.8, 0.2), 0.8, 0.005)
    for t in (-1.0, 0.0, 0.3337, 1.2, 1e3):
        cx, cy, vx, vy, ax, ay = com.sample(t)
        p, v, a = com(t)
        assert (p.tolist(), v.tolist(), a.tolist()) == ([cx, cy], [vx, vy], [ax, ay])
        assert com.zmp_of(p, a).tolist() == [com.zmp_of(cx, ax), com.zmp_of(cy, ay)]
