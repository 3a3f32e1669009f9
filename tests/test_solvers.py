"""Tests of the QP back-ends (wbc.solvers) on problems with an independent answer.

The reference of the small problems is closed form: the projection of a point c onto
{x : Σx = s, l <= x <= u} is x_i = clip(c_i − λ, l_i, u_i) with λ found by bisection, which
shares nothing with any QP solver.
"""

from __future__ import annotations

import numpy as np
import pytest

from wbc import solvers
from wbc.errors import ConfigError, SolverNotFound, UnknownNameError
from wbc.solvers import QpProblem, available_solvers, make_solver, solve_qp

BACKENDS = available_solvers()
PLAIN = ("proxsuite", "daqp-native", "daqp", "osqp", "quadprog", "clarabel", "proxqp")


def _projection(c, s, lo, hi):
    """argmin ½‖x − c‖² s.t. Σx = s, lo <= x <= hi, by bisection on the multiplier."""
    a, b = -1e3, 1e3
    for _ in range(200):
        lam = 0.5 * (a + b)
        if np.clip(c - lam, lo, hi).sum() > s:
            a = lam
        else:
            b = lam
    return np.clip(c - 0.5 * (a + b), lo, hi)


def _capped_simplex(n=12, seed=0):
    rng = np.random.default_rng(seed)
    c = rng.standard_normal(n)
    lo, hi = np.zeros(n), np.full(n, 0.3)
    p = QpProblem(np.eye(n), -c, np.ones((1, n)), np.array([1.0]), np.eye(n), lo, hi)
    return p, _projection(c, 1.0, lo, hi)


def test_the_five_qpsolvers_and_both_native_backends_are_available():
    for name in PLAIN:
        assert name in BACKENDS, f"{name} missing from {BACKENDS}"


@pytest.mark.parametrize("name", PLAIN)
@pytest.mark.parametrize("seed", (0, 1))
def test_every_backend_solves_the_projection(name, seed):
    p, x_ref = _capped_simplex(seed=seed)
    sol = solve_qp(p, name, "tight")
    assert sol.found and sol.status == "solved", sol
    assert np.max(np.abs(sol.x - x_ref)) < 1e-6
    eq, viol = p.residuals(sol.x)
    assert eq < 1e-7 and viol < 1e-7
    assert sol.solve_time > 0 and sol.solver


@pytest.mark.parametrize("name", PLAIN)
def test_one_sided_rows_and_infinite_bounds(name):
    # min ½‖x‖² + 1ᵀx  s.t. x_0 >= 0.25 (lower only), x_1 <= -2 (upper only), x_2 free
    n = 3
    C = np.eye(n)
    p = QpProblem(np.eye(n), np.ones(n), C=C, l=np.array([0.25, -np.inf, -np.inf]), u=np.array([np.inf, -2.0, np.inf]))
    sol = solve_qp(p, name, "tight")
    assert sol.found
    np.testing.assert_allclose(sol.x, [0.25, -2.0, -1.0], atol=1e-6)


@pytest.mark.parametrize("name", PLAIN)
def test_an_infeasible_problem_is_a_status_not_an_exception(name):
    n = 4
    C = np.vstack([np.eye(n)[:1], -np.eye(n)[:1]])  # x0 >= 1 and -x0 >= 1
    p = QpProblem(np.eye(n), np.ones(n), C=C, l=np.array([1.0, 1.0]), u=np.array([np.inf, np.inf]))
    sol = solve_qp(p, name, {"max_iter": 200})
    assert not sol.found and sol.x is None
    assert sol.status in ("infeasible", "max_iter", "failed")


@pytest.mark.parametrize("name", ("proxsuite", "daqp-native"))
def test_native_backends_keep_one_object_per_size(name):
    s = make_solver(name)
    p, _ = _capped_simplex(seed=0)
    first = s.solve(p)
    again = s.solve(p)
    assert s.created == 1
    assert again.found and again.iterations <= first.iterations  # warm: starts at the answer
    p2, x2 = _capped_simplex(n=9, seed=1)
    assert s.solve(p2).found and s.created == 2
    assert s.solve(p).found and s.created == 2  # the first size is still cached
    sol = s.solve(p2)
    assert np.max(np.abs(sol.x - x2)) < 1e-6


def test_proxsuite_warm_start_takes_fewer_iterations_on_a_nearby_problem():
    p, _ = _capped_simplex(seed=0)
    warm = make_solver("proxsuite")
    cold = make_solver("proxsuite", warm_start=False)
    warm.solve(p)
    cold.solve(p)
    p.g = p.g + 1e-3
    assert warm.solve(p).iterations <= cold.solve(p).iterations


def test_unknown_solver_lists_the_available_ones_and_how_to_install():
    with pytest.raises(SolverNotFound) as err:
        make_solver("gurobbi")
    msg = str(err.value)
    assert "proxsuite" in msg and "daqp" in msg and "pip install qpsolvers[NAME]" in msg
    assert isinstance(err.value, UnknownNameError)


def test_known_but_missing_solver_says_which_extra_to_install():
    missing = [s for s in solvers.QPSOLVERS_KNOWN if s not in solvers.qpsolvers_installed()]
    if not missing:
        pytest.skip("every qpsolvers back-end is installed")
    with pytest.raises(SolverNotFound, match=rf"pip install qpsolvers\[{missing[0]}\]"):
        make_solver(f"qpsolvers:{missing[0]}")


def test_qpsolvers_prefix_reaches_an_installed_solver():
    s = make_solver("qpsolvers:quadprog")
    p, x_ref = _capped_simplex()
    assert np.max(np.abs(s.solve(p).x - x_ref)) < 1e-8


def test_settings_groups():
    assert set(solvers.SETTINGS) == {"tight", "default", "loose"}
    eps = [solvers.SETTINGS[k]["eps_abs"] for k in ("tight", "default", "loose")]
    assert eps == sorted(eps) and len(set(eps)) == 3
    with pytest.raises(UnknownNameError, match="tight"):
        make_solver("proxsuite", "very-tight")
    with pytest.raises(ConfigError, match="eps"):
        make_solver("proxsuite", {"epsilon": 1e-3})
    s = make_solver("proxsuite", {"eps_abs": 1e-5})
    assert s.settings["eps_abs"] == 1e-5 and s.settings["max_iter"] == solvers.SETTINGS["default"]["max_iter"]


def test_loose_settings_are_less_accurate_on_a_weakly_curved_problem():
    # a direction of curvature 1e-6: the loose tolerance leaves it far from its optimum
    n = 6
    H = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1e-6])
    g = np.array([1.0, -1.0, 0.5, 0.0, 0.0, -1e-6])  # x5* = 1
    p = QpProblem(H, g, C=np.eye(n)[:1], l=np.array([-10.0]), u=np.array([10.0]))
    tight = solve_qp(p, "proxsuite", "tight").x
    loose = solve_qp(p, "proxsuite", "loose").x
    assert abs(tight[5] - 1.0) < 1e-3
    assert abs(loose[5] - 1.0) > 10 * abs(tight[5] - 1.0)


def test_problem_shapes_are_checked():
    with pytest.raises(ConfigError):
        QpProblem(np.eye(3), np.zeros(2))
    with pytest.raises(ConfigError):
        QpProblem(np.eye(2), np.zeros(2), np.ones((1, 3)), np.ones(1))
    with pytest.raises(ConfigError):
        QpProblem(np.eye(2), np.zeros(2), C=np.ones((2, 2)), l=np.zeros(1), u=np.zeros(2))
    p = QpProblem(np.eye(2), np.zeros(2))
    assert (p.n, p.n_eq, p.n_in) == (2, 0, 0)


# --------------------------------------------------------------------------- elimination
def _random_eq_qp(n=14, ne=5, n_in=6, seed=0):
    rng = np.random.default_rng(seed)
    L = rng.standard_normal((n, n))
    H = L @ L.T + 0.1 * np.eye(n)
    g = rng.standard_normal(n)
    A = rng.standard_normal((ne, n))
    b = rng.standard_normal(ne)
    C = rng.standard_normal((n_in, n))
    return H, g, A, b, C


@pytest.mark.parametrize("seed", range(5))
def test_elimination_spans_the_equalities_and_gives_the_kkt_solution(seed):
    H, g, A, b, C = _random_eq_qp(seed=seed)
    n, ne = H.shape[0], A.shape[0]
    e = solvers.EqualityElimination(n, ne)
    assert e.update(A, b)
    assert np.max(np.abs(A @ e.Z)) < 1e-12 and np.max(np.abs(A @ e.x0 - b)) < 1e-12
    assert np.linalg.matrix_rank(e.Z) == n - ne  # a basis, not just inside the null space
    # no inequality: the reduced minimiser is the KKT solution (numpy's dense solve)
    K = np.block([[H, A.T], [A, np.zeros((ne, ne))]])
    x_kkt = np.linalg.solve(K, np.concatenate([-g, b]))[:n]
    red = e.reduce(QpProblem(H, g, A, b))
    z = np.linalg.solve(red.H, -red.g)
    assert np.max(np.abs(e.expand(z) - x_kkt)) < 1e-9


@pytest.mark.parametrize("seed", range(3))
def test_eliminated_problem_with_inequalities_matches_the_equality_form(seed):
    H, g, A, b, C = _random_eq_qp(seed=seed)
    n, ne = H.shape[0], A.shape[0]
    x_free = np.linalg.lstsq(A, b, rcond=None)[0]
    u = C @ x_free + 0.05  # feasible, and tight enough that some rows bind
    lo = np.full(C.shape[0], -np.inf)
    p = QpProblem(H, g, A, b, C, lo, u)
    ref = solve_qp(p, "quadprog")
    e = solvers.EqualityElimination(n, ne)
    assert e.update(A, b)
    sol = solve_qp(e.reduce(p), "daqp-native")
    assert ref.found and sol.found
    assert np.max(np.abs(e.expand(sol.x) - ref.x)) < 1e-8
    assert np.max(C @ ref.x - u) > -1e-9  # at least one row active: the test exercises them


@pytest.mark.parametrize("seed", range(4))
def test_elimination_picks_the_basic_variables_of_lapack_getrf(seed):
    """The compiled LU (loops) pivots as LAPACK's getrf of Aᵀ (scipy's lu_factor): the same
    interchanges, the same factors to rounding, on dense and sparse rows of mixed scales."""
    import scipy.linalg

    rng = np.random.default_rng(seed)
    for trial in range(25):
        ne, n = int(rng.integers(3, 19)), 50
        A = rng.standard_normal((ne, n)) * (rng.random((ne, n)) < rng.uniform(0.3, 1.0))
        A[:, : min(6, ne)] *= 10.0 ** rng.integers(-2, 3)
        e = solvers.EqualityElimination(n, ne)
        assert e.update(A, rng.standard_normal(ne)), trial
        lu, piv = scipy.linalg.lu_factor(A.T)
        assert np.array_equal(e._ipiv - 1, piv), trial
        # the factors: e._work holds Aᵀ's LU in LAPACK's column-major order
        assert np.allclose(e._work.T, lu, rtol=1e-12, atol=1e-12 * np.abs(lu).max()), trial


def test_elimination_refuses_dependent_rows_and_recovers():
    H, g, A, b, C = _random_eq_qp(seed=7)
    n, ne = H.shape[0], A.shape[0]
    A_dep = A.copy()
    A_dep[-1] = A_dep[0] + A_dep[1]  # a dependent row
    e = solvers.EqualityElimination(n, ne)
    assert not e.update(A_dep, b)
    assert e.update(A, b) and np.max(np.abs(A @ e.Z)) < 1e-12
    # other basic variables when the rows change: the identity rows follow
    picks = e.picks
    A2 = A[:, ::-1].copy()
    assert e.update(A2, b) and np.max(np.abs(A2 @ e.Z)) < 1e-12 and np.max(np.abs(A2 @ e.x0 - b)) < 1e-12
    assert e.picks >= picks


def _inequality_qp(n=12, m=9, seed=0):
    rng = np.random.default_rng(seed)
    L = rng.standard_normal((n, n))
    H = L @ L.T + n * np.eye(n)
    g = 20.0 * rng.standard_normal(n)  # the unconstrained optimum far outside the box: rows bind
    C = rng.standard_normal((m, n))
    bu = rng.uniform(0.1, 1.0, m)
    bl = -rng.uniform(0.1, 1.0, m)
    bl[0] = -1e30  # one-sided
    return H, g, C, bu, bl


@pytest.mark.parametrize("seed", range(6))
def test_direct_daqp_call_equals_daqp_solve_bit_for_bit(seed):
    """DaqpCall runs DAQP's own C solver on its structs: the same x, multipliers, exit flag,
    iterations and final active set as ``daqp.solve`` on the same arrays and options, solve
    after solve with the warm start carried over (the values changed in place in between)."""
    import daqp

    from wbc.solvers.daqp_backend import DaqpSolver, _direct_functions

    if _direct_functions() is None:
        pytest.skip("daqp version without a checked struct layout: the wrapped call is used")
    solver = DaqpSolver()
    H, g, C, bu, bl = _inequality_qp(seed=seed)
    sense_a = np.zeros(C.shape[0], dtype=np.intc)
    sense_b = sense_a.copy()
    call = solver.raw_call(H, g, C, bu, bl, sense_b)
    assert type(call).__name__ == "DaqpCall"
    rng = np.random.default_rng(100 + seed)
    active = 0
    for _ in range(5):
        x, _, flag, info = daqp.solve(H, g, C, bu, bl, sense_a, **solver.options)
        flag_b, it_b = call()
        assert (flag, info["iterations"]) == (flag_b, it_b)
        assert np.array_equal(x, call.x) and np.array_equal(info["lam"], call.lam)
        assert np.array_equal(sense_a, sense_b)
        active += int(np.count_nonzero(call.lam))
        g += 0.5 * rng.standard_normal(g.size)  # in place: the call reads the new values
        bu *= 0.8
    assert active > 0  # some rows were active: the comparison covered the multipliers
    # the options reach the C solver: an iteration limit of 0 stops it as daqp.solve does
    lim = DaqpSolver(options={"iter_limit": 0})
    ones = np.ones(C.shape[0], dtype=np.intc)
    flag0 = daqp.solve(H, g, C, bu, bl, ones.copy(), **lim.options)[2]
    assert lim.raw_call(H, g, C, bu, bl, ones.copy())()[0] == flag0 == -4


def test_daqp_raw_call_without_the_direct_path_uses_daqp_solve():
    """An option the direct call does not set takes ``daqp.solve`` (the same interface)."""
    from wbc.solvers.daqp_backend import DaqpSolver

    solver = DaqpSolver(options={"eps_prox": 0.0})
    H, g, C, bu, bl = _inequality_qp(seed=7)
    call = solver.raw_call(H, g, C, bu, bl, np.zeros(C.shape[0], dtype=np.intc))
    assert type(call).__name__ == "_WrappedCall"
    flag, _ = call()
    assert flag == 1
    ref = DaqpSolver(options={"eps_prox": 0.0}).solve(QpProblem(H, g, C=C, l=bl, u=bu))
    assert np.abs(call.x - ref.x).max() < 1e-12
