"""Contacts: Jacobian rows and drifts, the contact conditions of Fig. 2 and the wrench cone.

Sign: f is the wrench of the environment on the robot at the contact frame origin, in the
contact frame's axes, z the surface normal into the robot.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.optimize import linprog

import wbc
from wbc.contacts import LineContact, PlaneContact, PointContact, split, stack_terms
from wbc.errors import ConfigError, UnknownNameError, WbcError

LOCAL = pin.ReferenceFrame.LOCAL
TALOS_SOLE = (0.205, 0.122)
ROWS = {"point": [0, 1, 2], "line": [0, 1, 2, 3, 5], "plane": [0, 1, 2, 3, 4, 5]}


def _contacts(robot):
    lx, ly = robot.sole_size
    return [
        PointContact(robot.hand("left")),
        LineContact(robot.foot("left"), ly),
        PlaneContact(robot.foot("right"), lx, ly),
    ]


# --------------------------------------------------------------------------- Jacobians and drifts
def test_contact_dimensions_and_layout(robot):
    for c in _contacts(robot):
        assert c.dim == len(ROWS[c.kind]) == len(c.component_names)
        np.testing.assert_array_equal(c.rows, ROWS[c.kind])
        f = np.arange(1.0, c.dim + 1)
        w = c.wrench6(f)
        np.testing.assert_array_equal(w[ROWS[c.kind]], f)
        assert np.count_nonzero(w) == c.dim
    assert _contacts(robot)[1].component_names == ("fx", "fy", "fz", "mx", "mz")


def test_contact_jacobians_and_drifts_match_finite_differences(robot, random_state, fd):
    """terms(robot).J (and jacobian(robot)): rows of the LOCAL frame Jacobian; .drift: rows of the classical
    acceleration [Rᵀ p̈; Rᵀ ω̇] at q̈ = 0, both from finite differences of the placements."""
    worst_J = worst_a = 0.0
    for seed in range(3):
        q, v, _ = random_state(robot, seed)
        robot.update(q, v)
        for c in _contacts(robot):
            t = c.terms(robot)
            fid = robot.frame_id(c.frame)
            J_fd = fd.jacobian(robot, q, fid, LOCAL)[c.rows]
            _, a_local = fd.classical_acceleration(robot, q, v, fid)
            assert t.J.shape == (c.dim, robot.nv) and t.drift.shape == (c.dim,)
            np.testing.assert_array_equal(c.jacobian(robot), t.J)  # the J of terms, alone
            eJ = np.abs(t.J - J_fd).max()
            ea = np.abs(t.drift - a_local[c.rows]).max()
            assert eJ < 1e-7 * max(1.0, np.abs(J_fd).max())
            assert ea < 1e-7 * max(1.0, np.abs(a_local).max())
            worst_J, worst_a = max(worst_J, eJ), max(worst_a, ea)
    assert worst_J < 1e-7 and worst_a < 1e-6


def test_stack_and_split(robot, random_state):
    q, v, _ = random_state(robot, 0)
    robot.update(q, v)
    cs = _contacts(robot)
    J, a = stack_terms(robot, cs)
    assert J.shape == (3 + 5 + 6, robot.nv) and a.shape == (14,)
    i = 0
    for c in cs:
        t = c.terms(robot)
        np.testing.assert_array_equal(J[i : i + c.dim], t.J)
        np.testing.assert_array_equal(a[i : i + c.dim], t.drift)
        i += c.dim
    parts = split(cs, np.arange(14.0))
    assert [p.tolist() for p in parts] == [[0, 1, 2], [3, 4, 5, 6, 7], [8, 9, 10, 11, 12, 13]]
    J0, a0 = stack_terms(robot, [])
    assert J0.shape == (0, robot.nv) and a0.shape == (0,)


def test_stabilisation_adds_kp_error_and_kd_velocity(robot, random_state):
    """With gains, the drift becomes J̇v + kp e + kd J v, e = log6(oMc_ref⁻¹ oMc) (current
    relative to the anchor), so that Jc q̈ + drift = 0 means ë = -kp e - kd ė near e = 0."""
    lx, ly = robot.sole_size
    q, v, _ = random_state(robot, 0)
    robot.update(q, v)
    c = PlaneContact(robot.foot("left"), lx, ly, kp=50.0, kd=10.0)
    plain = PlaneContact(robot.foot("left"), lx, ly)
    c.anchor(robot)
    t, t0 = c.terms(robot), plain.terms(robot)
    np.testing.assert_allclose(t.drift, t0.drift + 10.0 * (t0.J @ v), atol=1e-12)  # e = 0 at the anchor
    # displace the anchor by a known twist ξ: oMc_ref = oMc exp(-ξ), so e = ξ
    xi = np.array([0.01, -0.02, 0.005, 0.02, -0.01, 0.03])
    c.oMc_ref = robot.placement(c.frame) * pin.exp6(-xi)
    np.testing.assert_allclose(c.terms(robot).drift, t0.drift + 50.0 * xi + 10.0 * (t0.J @ v), atol=1e-10)
    # a line contact drops the free rotation about y from the error too
    line = LineContact(robot.foot("left"), ly, kp=50.0)
    line.oMc_ref = c.oMc_ref
    np.testing.assert_allclose(line.terms(robot).drift, t0.drift[ROWS["line"]] + 50.0 * xi[ROWS["line"]], atol=1e-10)


# --------------------------------------------------------------------------- wrench cone vs LP
def _corners(lx, ly) -> np.ndarray:
    X, Y = lx / 2, ly / 2
    return np.array([[sx * X, sy * Y, 0.0] for sx in (1, -1) for sy in (1, -1)])


def _wrench_of_corner_forces(corners, forces) -> np.ndarray:
    """w = Σ [f_i; p_i × f_i] at the sole centre."""
    return np.concatenate([forces.sum(0), np.cross(corners, forces).sum(0)])


def _lp_margin(w, corners, mu) -> float:
    """Signed margin s* of w against the corner-force model, by an LP: the largest s such that
    corner forces exist with Σ [f_i; p_i × f_i] = w and ±f_x,i + s <= μ f_z,i, ±f_y,i + s <= μ f_z,i,
    s <= f_z,i. s* >= 0 iff w is generated by forces in the four friction pyramids."""
    n = len(corners)
    nz = 3 * n + 1
    A_eq = np.zeros((6, nz))
    for i, p in enumerate(corners):
        A_eq[:3, 3 * i : 3 * i + 3] = np.eye(3)
        A_eq[3:, 3 * i : 3 * i + 3] = pin.skew(p)
    rows = []
    for i in range(n):
        for axis in (0, 1):
            for s in (1.0, -1.0):
                r = np.zeros(nz)
                r[3 * i + axis], r[3 * i + 2], r[-1] = s, -mu, 1.0
                rows.append(r)
        r = np.zeros(nz)
        r[3 * i + 2], r[-1] = -1.0, 1.0
        rows.append(r)
    cost = np.zeros(nz)
    cost[-1] = -1.0
    res = linprog(
        cost,
        A_ub=np.array(rows),
        b_ub=np.zeros(len(rows)),
        A_eq=A_eq,
        b_eq=w,
        bounds=[(None, None)] * nz,
        method="highs",
    )
    assert res.status == 0, res.message
    return float(res.x[-1])


def test_corner_pyramid_wrenches_pass_the_wrench_cone():
    """Any forces in the corners' pyramids |f_x|, |f_y| <= μ_p f_z (μ_p = μ cos(π/4)) give a
    wrench inside PlaneContact.wrench_cone(): U w <= 1e-9 (f_z ~ 100 N)."""
    c = PlaneContact("sole", *TALOS_SOLE, mu=0.7)
    mu_p = 0.7 * math.cos(math.pi / 4)
    U = c.wrench_cone()
    assert U.shape == (16, 6)
    corners = _corners(*TALOS_SOLE)
    rng = np.random.default_rng(0)
    worst = -np.inf
    for k in range(500):
        fz = rng.uniform(0, 100, 4)
        if k % 5 == 0:
            fz[rng.integers(4, size=2)] = 0.0  # some corners unloaded
        ft = mu_p * fz[:, None] * rng.uniform(-1, 1, (4, 2))
        if k % 3 == 0:
            ft = mu_p * fz[:, None] * rng.choice([-1.0, 1.0], (4, 2))  # at the pyramid's edges
        w = _wrench_of_corner_forces(corners, np.column_stack([ft, fz]))
        worst = max(worst, (U @ w).max())
    assert worst <= 1e-9
    # the corners() helper is the same rectangle
    assert {tuple(p) for p in c.corners()} == {tuple(p) for p in corners}


@pytest.mark.parametrize("size,mu", [(TALOS_SOLE, 0.7), ((0.18, 0.07), 0.5), ((0.1, 0.2), 1.0)])
def test_wrench_cone_verdict_equals_lp(size, mu):
    """On random wrenches around the cone's boundary, U w <= 0 exactly when an LP finds corner
    forces in the friction pyramids producing w (wrenches within 1e-4 N of the boundary, by
    the LP's signed margin with f_z = 1 N, are left out)."""
    c = PlaneContact("sole", *size, mu=mu)
    mu_p = mu * math.cos(math.pi / 4)
    X, Y = size[0] / 2, size[1] / 2
    U = c.wrench_cone()
    corners = _corners(*size)
    rng = np.random.default_rng(1)
    scale = np.array([mu_p, mu_p, 1.0, Y, X, mu_p * (X + Y)])
    agree = inside = outside = 0
    for k in range(320):
        w = scale * rng.uniform(-1, 1, 6) * rng.uniform(0.4, 1.3)
        w[2] = 1.0 if k % 10 else -rng.uniform(0, 0.2)  # mostly unit normal force, some pulling
        s = _lp_margin(w, corners, mu_p)
        if abs(s) < 1e-4:
            continue
        cone_in = bool((U @ w).max() <= 0.0)
        assert cone_in == (s > 0), f"cone says {cone_in}, LP margin {s:.3e} for w = {w}"
        agree += 1
        inside += cone_in
        outside += not cone_in
    assert agree >= 200 and inside >= 40 and outside >= 40


# --------------------------------------------------------------------------- paper bounds vs cone
def _paper_ok(c, w, tol=1e-12) -> bool:
    C, d = c.inequalities()
    return bool(np.all(C @ w <= d + tol))


def _cone_ok(c, w, tol=1e-12) -> bool:
    return bool(np.all(c.wrench_cone() @ w <= tol))


def test_paper_bounds_and_wrench_cone_differ_both_ways():
    """The paper's independent bounds (Fig. 2 as rows, 4-facet inner pyramid) and the
    rectangle's wrench cone (same μ_p) share the friction and CoP rows; they differ in the yaw
    moment, and neither contains the other:

    * the cone is stricter where tangential force, CoP and yaw moment combine: with
      f_x = f_y = μ_p f_z the corners' friction is used up, so any m_z ≠ 0, even |m_z| <= μ' f_z,
      is infeasible (paper passes, cone and LP fail); with all the load on one corner
      (CoP at a corner, f_t at the limit), m_z is fixed at -μ_p (X+Y) f_z and m_z = 0 fails;
    * the paper is stricter on pure yaw: it caps |m_z| <= μ' f_z (μ' = 0.01 m), while with no
      tangential force the sole's friction resists up to μ_p (X+Y) f_z (0.081 f_z on Talos):
      m_z = 3 μ' f_z fails the paper's rows, passes the cone and the LP;
    * with f_x alone at the limit, the cone allows |m_z| <= μ_p X f_z (0.051 f_z) and the paper
      μ' f_z: the paper is the stricter.
    The LP (corner forces in the pyramids) is the ground truth of the rectangle model.
    """
    c = PlaneContact("sole", *TALOS_SOLE, mu=0.7, mu_torsion=0.01)
    mp, mt = c.mu_pyramid, c.mu_torsion
    assert mp == pytest.approx(0.7 * math.cos(math.pi / 4))
    X, Y = TALOS_SOLE[0] / 2, TALOS_SOLE[1] / 2
    corners = _corners(*TALOS_SOLE)
    fz = 100.0

    def verdicts(w):
        w = np.asarray(w, float) * fz
        return _paper_ok(c, w, 1e-9), _cone_ok(c, w, 1e-9), _lp_margin(w / fz, corners, mp) >= -1e-7

    # cone stricter: tangential force at the limit on both axes plus yaw within μ'
    assert verdicts([mp, mp, 1, 0, 0, mt]) == (True, False, False)
    assert verdicts([mp, mp, 1, 0, 0, 0]) == (True, True, True)
    # cone stricter: load on the corner (-X, +Y) with friction at the limit needs m_z = -μ_p (X+Y) f_z
    assert verdicts([mp, mp, 1, Y, X, 0]) == (True, False, False)
    assert verdicts([mp, mp, 1, Y, X, -mp * (X + Y)]) == (False, True, True)
    # paper stricter: pure yaw moment above μ' f_z, below the sole's torsional capacity
    assert verdicts([0, 0, 1, 0, 0, 3 * mt]) == (False, True, True)
    assert verdicts([0, 0, 1, 0, 0, 1.01 * mp * (X + Y)]) == (False, False, False)
    # f_x alone at the limit: cone allows |m_z| <= μ_p X f_z > μ' f_z
    assert mt < mp * X
    assert verdicts([mp, 0, 1, 0, 0, 0.99 * mp * X]) == (False, True, True)
    assert verdicts([mp, 0, 1, 0, 0, 1.01 * mp * X]) == (False, False, False)


def test_wrench_cone_shares_the_paper_rows_except_yaw():
    """The cone's first 8 rows are exactly the paper's friction-pyramid and CoP rows (4 facets,
    inner); hence on random wrenches, inside the cone implies every paper row but torsion."""
    c = PlaneContact("sole", *TALOS_SOLE, mu=0.8, n_facets=4, inner=True)
    U = c.wrench_cone()
    C, d = c.inequalities()
    assert np.all(d == 0.0)
    torsion = (C[:, 5] != 0) & (C[:, [0, 1, 3, 4]] == 0).all(1)
    unilateral = (C[:, 2] == -1) & (np.count_nonzero(C, axis=1) == 1)
    assert torsion.sum() == 2 and unilateral.sum() == 1
    paper = C[~torsion & ~unilateral]
    assert {tuple(np.round(r, 12)) for r in paper} == {tuple(np.round(r, 12)) for r in U[:8]}
    rng = np.random.default_rng(2)
    X, Y = TALOS_SOLE[0] / 2, TALOS_SOLE[1] / 2
    n_in = 0
    for _ in range(2000):
        w = np.array([0.6, 0.6, 1.0, Y, X, 0.6 * (X + Y)]) * rng.uniform(-1, 1, 6)
        w[2] = 1.0
        if (U @ w).max() <= 0:
            n_in += 1
            assert np.all(paper @ w <= 1e-12)
    assert n_in > 100


# --------------------------------------------------------------------------- rows vs exact margins
def _all_rows_ok(c, f, tol=1e-12) -> bool:
    C, d = c.inequalities()
    return bool(np.all(C @ f <= d + tol))


def _make(kind, **kw):
    if kind == "point":
        return PointContact("c", **kw)
    if kind == "line":
        return LineContact("c", 0.12, **kw)
    return PlaneContact("c", 0.2, 0.12, **kw)


def _random_wrench(c, rng):
    """A wrench scattered around the boundaries of c's conditions (each within ±120 % of its bound)."""
    fz = 100 * rng.uniform(-0.1, 1.0)
    f = np.zeros(c.dim)
    f[2] = fz
    f[:2] = c.mu * abs(fz) * rng.uniform(-1.1, 1.1, 2)
    if c.kind != "point":
        f[3] = abs(fz) * c.ly / 2 * rng.uniform(-1.2, 1.2)
        f[-1] = abs(fz) * c.mu_torsion * rng.uniform(-1.2, 1.2)
    if c.kind == "plane":
        f[4] = abs(fz) * c.lx / 2 * rng.uniform(-1.2, 1.2)
    return f


@pytest.mark.parametrize("kind", ["point", "line", "plane"])
@pytest.mark.parametrize("n_facets", [4, 8])
def test_inner_pyramid_rows_imply_exact_margins(kind, n_facets):
    """inner=True: the polygon of n facets at μ cos(π/n) is inscribed in the circle of radius μ,
    so C f <= d implies every exact margin >= 0; the converse fails only in the friction cone's
    sliver between polygon and circle."""
    c = _make(kind, mu=0.6, n_facets=n_facets, inner=True, f_max=80.0)
    assert c.mu_pyramid == pytest.approx(0.6 * math.cos(math.pi / n_facets))
    assert c.inequalities()[0].shape == (2 + n_facets + {"point": 0, "line": 4, "plane": 6}[kind], c.dim)
    rng = np.random.default_rng(n_facets)
    n_rows_ok = n_sliver = 0
    for _ in range(3000):
        f = _random_wrench(c, rng)
        m = c.margins(f)
        if _all_rows_ok(c, f):
            n_rows_ok += 1
            assert min(m.values()) >= -1e-9, m
        elif c.satisfied(f):
            n_sliver += 1
            # only the friction rows can be the difference
            assert c.mu_pyramid * f[2] < math.hypot(f[0], f[1]) <= c.mu * f[2] + 1e-9
    assert n_rows_ok > 100 and n_sliver > 0
    # witnesses: at a facet normal on the circle: exact margin 0, rows violated;
    # at a polygon vertex (angle π/n) on the circle: both on their boundary.
    fz = 50.0
    f = np.zeros(c.dim)
    f[:3] = [c.mu * fz, 0, fz]
    assert c.margins(f)["friction"] == pytest.approx(0, abs=1e-9) and not _all_rows_ok(c, f, 1e-9)
    a = math.pi / n_facets
    f[:3] = [c.mu * fz * math.cos(a), c.mu * fz * math.sin(a), fz]
    assert c.margins(f)["friction"] == pytest.approx(0, abs=1e-9) and _all_rows_ok(c, f, 1e-9)


@pytest.mark.parametrize("kind", ["point", "plane"])
@pytest.mark.parametrize("n_facets", [4, 8])
def test_outer_pyramid_is_implied_by_exact_margins(kind, n_facets):
    """inner=False: the polygon circumscribes the circle: exact margins >= 0 imply C f <= d;
    its vertex (angle π/n, radius μ f_z / cos(π/n)) passes the rows and fails the exact check."""
    c = _make(kind, mu=0.6, n_facets=n_facets, inner=False)
    assert c.mu_pyramid == 0.6
    rng = np.random.default_rng(10 + n_facets)
    n_ok = 0
    for _ in range(3000):
        f = _random_wrench(c, rng)
        if c.satisfied(f, tol=0.0):
            n_ok += 1
            assert _all_rows_ok(c, f, 1e-9)
    assert n_ok > 100
    fz, a = 50.0, math.pi / n_facets
    f = np.zeros(c.dim)
    f[:3] = [c.mu * fz * math.cos(a) / math.cos(a), c.mu * fz * math.sin(a) / math.cos(a), fz]
    assert _all_rows_ok(c, f, 1e-9) and c.margins(f)["friction"] < -1.0


@pytest.mark.parametrize("kind", ["line", "plane"])
def test_moment_margins_equal_their_rows(kind):
    """CoP and torsion conditions are linear: each exact margin is minus the worse of its two rows."""
    c = _make(kind, mu_torsion=0.02)
    C, d = c.inequalities()
    comp = {"cop_y": 3, "torsion": c.dim - 1, "cop_x": 4}
    rng = np.random.default_rng(3)
    for _ in range(200):
        f = _random_wrench(c, rng)
        m = c.margins(f)
        for name, idx in comp.items():
            if name == "cop_x" and kind == "line":
                assert name not in m
                continue
            others = [j for j in range(c.dim) if j not in (2, idx)]
            sel = (C[:, idx] != 0) & (C[:, others] == 0).all(1)
            assert sel.sum() == 2
            assert m[name] == pytest.approx(-(C[sel] @ f - d[sel]).max(), abs=1e-12)


def test_cop_of_a_single_normal_force():
    """A normal force f_z at (p_x, p_y) on the sole has its CoP there: m = p × f."""
    c = PlaneContact("c", *TALOS_SOLE)
    line = LineContact("c", TALOS_SOLE[1])
    for p in ([0.05, -0.02, 0], [-0.1, 0.06, 0], [0, 0, 0]):
        w = _wrench_of_corner_forces(np.array([p]), np.array([[0.0, 0.0, 80.0]]))
        np.testing.assert_allclose(c.cop(w), p[:2], atol=1e-15)
        assert c.cop_margin(w) == pytest.approx(min(0.1025 - abs(p[0]), 0.061 - abs(p[1])))
        assert c.satisfied(w)
        np.testing.assert_allclose(line.cop(w[[0, 1, 2, 3, 5]]), [0, p[1]], atol=1e-15)
    w = _wrench_of_corner_forces(np.array([[0.11, 0, 0]]), np.array([[0.0, 0.0, 80.0]]))
    assert c.cop_margin(w) < 0 and c.margins(w)["cop_x"] < 0 and not c.satisfied(w)
    assert np.all(np.isinf(c.cop(np.zeros(6))))


# --------------------------------------------------------------------------- f_max and ramp
def test_f_max_and_ramp():
    c = PlaneContact("c", *TALOS_SOLE, f_min=5.0, f_max=500.0)

    def bounds():
        C, d = c.inequalities()
        only_fz = (np.count_nonzero(C, axis=1) == 1) & (C[:, 2] != 0)
        lo = [-di for Ci, di in zip(C[only_fz], d[only_fz], strict=True) if Ci[2] < 0]
        up = [di for Ci, di in zip(C[only_fz], d[only_fz], strict=True) if Ci[2] > 0]
        return lo, up

    assert c.ramp == 1.0 and bounds() == ([5.0], [500.0])
    f = np.array([0, 0, 520.0, 0, 0, 0])
    assert c.margins(f)["f_max"] == pytest.approx(-20.0) and not c.satisfied(f)
    c.ramp = 0.3  # making or breaking contact: the upper bound is scaled
    assert c.fz_upper() == pytest.approx(150.0) and bounds() == ([5.0], [pytest.approx(150.0)])
    c.ramp = 0.005  # below f_min: the lower bound follows the upper one down
    assert c.fz_upper() == pytest.approx(2.5) and c.fz_lower() == pytest.approx(2.5)
    c.ramp = 0.0  # released: f_z = 0 only
    assert bounds() == ([0.0], [0.0])
    assert c.satisfied(np.zeros(6)) and not c.satisfied(np.array([0, 0, 1.0, 0, 0, 0]))
    # without f_max: no upper row at full contact, ramp_force while ramping
    c = PointContact("c")
    C, d = c.inequalities()
    assert math.isinf(c.fz_upper()) and "f_max" not in c.margins(np.array([0, 0, 1e6]))
    assert C.shape == (1 + 4, 3) and not np.any((C[:, 2] > 0) & (np.count_nonzero(C, axis=1) == 1))
    c.ramp = 0.5
    assert c.fz_upper() == pytest.approx(0.5 * c.ramp_force)
    assert c.margins(np.array([0, 0, 600.0]))["f_max"] == pytest.approx(-100.0)


def test_a_ramp_rewrites_the_fz_bounds_only_and_equals_a_rebuild():
    """While only the ramp moves, ``inequalities()`` keeps C (the same object) and writes the
    f_z bounds of d anew; every step equals the rows built afresh (``_build_inequalities``), the
    upper bound's row appearing and going with the ramp (f_max infinite) included, for each kind,
    bilateral too. A subclass with rows of its own is rebuilt."""

    class Softer(PlaneContact):
        def _build_inequalities(self):
            C, d = super()._build_inequalities()
            return C, d * (1.0 + self.ramp)  # rows that read the ramp their own way

    rng = np.random.default_rng(3)
    ramps = [1.0, 0.7, 0.7, 0.2, 0.0, 1.0, 1.0, 0.5, 0.9, 1.0, *rng.uniform(0.0, 1.0, 20)]
    made = [PlaneContact("c", *TALOS_SOLE, f_min=5.0, f_max=500.0), PlaneContact("c", *TALOS_SOLE),
            LineContact("c", TALOS_SOLE[1], f_max=300.0), PointContact("c"),
            PlaneContact("c", *TALOS_SOLE, bilateral=True, f_max=200.0), Softer("c", *TALOS_SOLE, f_max=400.0)]
    moves = sum(a != b for a, b in zip(ramps[:-1], ramps[1:], strict=True))
    for c in made:
        kept = 0  # steps where the ramp moved and C stayed the same object
        C_last, last = None, None
        for ramp in ramps:
            c.ramp = ramp
            C, d = c.inequalities()
            C0, d0 = c._build_inequalities()
            assert np.array_equal(C, C0) and np.array_equal(d, d0), (type(c).__name__, ramp)
            assert not C.flags.writeable and not d.flags.writeable
            kept += C is C_last and ramp != last
            C_last, last = C, ramp
        if isinstance(c, Softer):
            assert kept == 0  # rebuilt at every move
        elif c.bilateral or math.isfinite(c.f_max):
            assert kept == moves  # one C throughout
        else:  # f_max infinite: the upper row appears and goes at ramp 1 (rebuilt there only)
            assert 0 < kept < moves


def test_bilateral_contact_bounds_force_components_only():
    c = PlaneContact("c", *TALOS_SOLE, bilateral=True, f_max=200.0)
    C, d = c.inequalities()
    assert C.shape == (6, 6) and np.all(d == 200.0) and np.all(C[:, 3:] == 0)
    f = np.array([-150.0, 190.0, -199.0, 50.0, -50.0, 30.0])  # pulls and pushes, any moment
    assert c.satisfied(f) and np.all(C @ f <= d)
    f[1] = 201.0
    assert not c.satisfied(f) and not np.all(C @ f <= d)
    free = PointContact("c", bilateral=True)
    assert free.inequalities()[0].shape == (0, 3) and free.satisfied(np.array([1e6, -1e6, -1e6]))


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize("mu", [0.0, -0.3, math.nan, math.inf])
def test_non_positive_mu_is_rejected(mu):
    for make in (
        lambda: PointContact("c", mu),
        lambda: LineContact("c", 0.1, mu),
        lambda: PlaneContact("c", 0.2, 0.1, mu),
    ):
        with pytest.raises(ConfigError, match="mu must be positive"):
            make()


@pytest.mark.parametrize(
    "kw,match",
    [
        (dict(lx=0.0), "lx"),
        (dict(lx=-0.2), "lx"),
        (dict(ly=0.0), "length"),
        (dict(ly=-0.1), "length"),
        (dict(mu_torsion=0.0), "mu_torsion"),
        (dict(f_min=-1.0), "f_min"),
        (dict(f_max=0.0), "f_max"),
        (dict(f_min=10.0, f_max=5.0), "f_max"),
        (dict(n_facets=2), "n_facets"),
        (dict(n_facets=4.5), "n_facets"),
        (dict(kp=-1.0), "gains"),
        (dict(kd=-1.0), "gains"),
    ],
)
def test_bad_contact_parameters_are_rejected(kw, match):
    args = {"lx": 0.2, "ly": 0.1}
    args.update(kw)
    lx, ly = args.pop("lx"), args.pop("ly")
    with pytest.raises(ConfigError, match=match) as exc:
        PlaneContact("sole", lx, ly, **args)
    assert isinstance(exc.value, WbcError)


def test_bad_frame_and_wrench_shape(robot):
    with pytest.raises(ConfigError, match="frame"):
        PointContact("")
    c = PointContact("left_hand_typo")
    with pytest.raises(UnknownNameError, match="unknown frame 'left_hand_typo'"):
        c.terms(robot)
    with pytest.raises(ConfigError, match=r"shape \(6,\)"):
        PlaneContact("c", 0.2, 0.1).margins(np.zeros(5))


def test_contact_on_the_robot_sole_matches_profile(robot):
    lx, ly = robot.sole_size
    c = wbc.PlaneContact(robot.foot("left"), lx, ly)
    assert c.fid(robot) == robot.frame_id(robot.foot("left")) and c.name == robot.foot("left")
    assert (c.lx, c.ly) == robot.sole_size



def test_wrench6_into_an_array(robot):
    """wrench6(f, out) writes the full wrench into out (zeros elsewhere, whatever out held)."""
    for c in _contacts(robot):
        f = np.arange(1.0, c.dim + 1)
        out = np.full(6, np.nan)
        assert c.wrench6(f, out) is out
        np.testing.assert_array_equal(out, c.wrench6(f))


def test_a_moving_reference_is_written_in_place_and_owned(robot, random_state):
    """set_reference at every step (a hand sliding on a surface) writes into the contact's own
    placement and rates: the revision stays (compiled code keeps its declaration) and the
    stabilisation follows the new values; a caller's objects are copied, never written; a rate
    going to None and back, and an anchor assigned from outside, are new declarations."""
    lx, ly = robot.sole_size
    q, v, _ = random_state(robot, 0)
    robot.update(q, v)
    c = PlaneContact(robot.foot("left"), lx, ly, kp=50.0, kd=10.0)
    c.validate(robot)
    rng = np.random.default_rng(1)
    M, w, a = pin.SE3.Random(), rng.standard_normal(6), rng.standard_normal(6)
    c.set_reference(M, w, a)
    rev, held = c.revision, (c.oMc_ref, c.ref_velocity, c.ref_acceleration)
    M2, w2, a2 = pin.SE3.Random(), rng.standard_normal(6), rng.standard_normal(6)
    c.set_reference(M2, w2, a2)
    assert c.revision == rev and all(x is y for x, y in zip(held, (c.oMc_ref, c.ref_velocity, c.ref_acceleration),
                                                            strict=True))
    assert c.oMc_ref.isApprox(M2, 0.0) and np.array_equal(c.ref_velocity, w2) and np.array_equal(c.ref_acceleration, a2)
    fresh = PlaneContact(robot.foot("left"), lx, ly, kp=50.0, kd=10.0)
    fresh.validate(robot)
    fresh.set_reference(M2, w2, a2)
    J = c.jacobian(robot)
    assert np.array_equal(c.stabilisation(robot, J), fresh.stabilisation(robot, J))
    w2[:] = 0.0  # the caller's arrays and placement are not the contact's
    M2.translation = np.zeros(3)
    assert np.array_equal(c.ref_velocity, fresh.ref_velocity) and c.oMc_ref.isApprox(fresh.oMc_ref, 0.0)
    c.set_reference(M, None, a)  # a rate dropped: a new declaration
    assert c.revision > rev and c.ref_velocity is None
    rev = c.revision
    c.set_reference(M, w, a)
    assert c.revision > rev and np.array_equal(c.ref_velocity, w)
    shared = pin.SE3.Random()  # assigned from outside: set_reference does not write into it
    c.oMc_ref = shared
    before = pin.SE3(shared)
    c.set_reference(M2, w, a)
    assert shared.isApprox(before, 0.0) and c.oMc_ref is not shared and c.oMc_ref.isApprox(M2, 0.0)


def test_validating_a_contact_again_leaves_its_revision(talos):
    """A controller validates each contact it meets once (``Contact.validate``: its frame's id
    among them); a second controller's validation of the same contact on the same robot is no
    change (the revision stays, so the first controller's kept build stays kept), one where the
    frame's id is another (a model with other frames) is (the revision moves)."""
    c = PlaneContact(talos.foot("left"), *TALOS_SOLE)
    c.validate(talos)
    rev = c.revision
    c.validate(talos)
    assert c.revision == rev and c.fid(talos) == talos.frame_id(c.frame)
    object.__setattr__(c, "_fid", -1)  # the id a model with other frames gave it (no revision moved)
    c.validate(talos)
    assert c.revision > rev and c.fid(talos) == talos.frame_id(c.frame)
