"""QP back-ends: native proxsuite (dense, warm-started, reused) and any qpsolvers solver.

A problem is data, handed to a back-end by name::

    minimise    ½ xᵀ H x + gᵀ x
    subject to  A x = b,    l <= C x <= u      (l, u may hold ±inf)

:class:`QpProblem` holds it; :func:`solve_qp` solves it once; :func:`make_solver` returns a
back-end object that a controller keeps between control steps:

* ``"proxsuite"``: proxsuite's dense ProxQP, called natively. One solver object per
  problem size, kept and reused: :meth:`ProxsuiteSolver.solve` calls ``update`` + ``solve``
  warm-started from the previous result, and builds a new object only for a size it has
  not seen (with a controller, that is when the contact set changes).
* ``"daqp-native"``: DAQP (a dual active-set method, exact up to rounding) called natively,
  one ``daqp.solve`` per problem, each starting from the previous active set of its size.

``EqualityElimination`` turns an equality-constrained QP into one over the null space of its
equalities (variable reduction), for any back-end.
* ``"daqp"``, ``"osqp"``, ``"quadprog"``, ``"clarabel"``, ``"proxqp"``, or
  ``"qpsolvers:<name>"`` for any solver qpsolvers knows: through
  ``qpsolvers.solve_problem``, warm-started by the previous x where the solver accepts it.

Tolerances come as named settings groups (:data:`SETTINGS`: ``"tight"``, ``"default"``,
``"loose"``), translated to each back-end's own option names (:data:`OPTION_NAMES`); a
dict of the groups' keys overrides them (``{"group": "tight", "max_iter": 50}``), and raw
back-end options go in ``options``.

A back-end never raises on a numerical failure: :class:`Solution` carries ``found`` and a
``status`` (``"solved"``, ``"infeasible"``, ``"max_iter"``, ``"failed"``). An unknown or
uninstalled back-end raises :class:`wbc.errors.SolverNotFound` with the list of available
ones and how to install the missing one.
"""

from __future__ import annotations

import math
import time
import warnings
from ctypes import c_int
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError, SolverNotFound, UnknownNameError

#: Named tolerance groups. ``eps_abs``: absolute primal and dual residual (same units as the
#: problem rows, here N, N·m and m/s²); ``eps_rel``: relative part; ``max_iter``: iterations.
#: "default" is what the QP controller needs for its forces to stay within 1 N of the tight
#: solve (measured in benchmarks/bench_solvers.py); "loose" shows why that matters.
SETTINGS: dict[str, dict[str, float]] = {
    "tight": {"eps_abs": 1e-10, "eps_rel": 0.0, "max_iter": 10_000},
    "default": {"eps_abs": 1e-8, "eps_rel": 0.0, "max_iter": 1_000},
    "loose": {"eps_abs": 1e-3, "eps_rel": 0.0, "max_iter": 1_000},
}

#: The back-ends wbc names directly (beside ``qpsolvers:<name>``).
QPSOLVERS_NAMES = ("daqp", "osqp", "quadprog", "clarabel", "proxqp")

#: Solvers qpsolvers 4 can drive when installed (for the install hint).
QPSOLVERS_KNOWN = (
    "clarabel", "copt", "cvxopt", "daqp", "ecos", "gurobi", "highs", "hpipm", "jaxopt_osqp", "kvxopt",
    "mosek", "nppro", "osqp", "pdhcg", "piqp", "proxqp", "pyqpmad", "qpalm", "qpax", "qpoases",
    "qpswift", "qtqp", "quadprog", "scs", "sip",
)


def _daqp_options(s: dict) -> dict:
    # an exact active-set method: eps_abs is its primal feasibility tolerance; its dual
    # tolerance (default 1e-12) is kept, it decides the active set
    return {"primal_tol": max(s["eps_abs"], 1e-12), "iter_limit": int(s["max_iter"])}


def _osqp_options(s: dict) -> dict:
    # An ADMM stops on residuals of its scaled problem: at the same eps_abs it leaves the
    # weakly curved directions of the QP controller's problems (internal forces) tens of
    # newtons away (measured: 10-150 N at 1e-8), so its tolerance is taken 100× tighter.
    # polishing: one active-set refinement at the end.
    return {"eps_abs": s["eps_abs"] * 1e-2, "eps_rel": s["eps_rel"] * 1e-2, "max_iter": int(s["max_iter"]) * 100,
            "polishing": True, "verbose": False}


def _clarabel_options(s: dict) -> dict:
    eps = max(s["eps_abs"], 1e-10)  # an interior-point method stops short of 1e-10 in double
    return {"tol_gap_abs": eps, "tol_gap_rel": eps, "tol_feas": eps, "tol_ktratio": min(1e-6, eps * 100),
            "max_iter": int(min(s["max_iter"], 200)), "verbose": False}


def _proxqp_options(s: dict) -> dict:
    return {"eps_abs": s["eps_abs"], "eps_rel": s["eps_rel"], "max_iter": int(s["max_iter"])}


#: How a settings group becomes each back-end's options.
OPTION_NAMES = {
    "proxsuite": _proxqp_options,
    "proxqp": _proxqp_options,
    "daqp": _daqp_options,
    "daqp-native": _daqp_options,
    "osqp": _osqp_options,
    "clarabel": _clarabel_options,
    "quadprog": lambda s: {},  # an exact active-set method: no tolerance to set
}


@dataclass
class QpProblem:
    """min ½ xᵀHx + gᵀx  s.t.  A x = b,  l <= C x <= u.

    Shapes: H (n, n) symmetric PSD, g (n,), A (n_eq, n), b (n_eq,), C (n_in, n), l, u (n_in,).
    ``l``/``u`` may hold -inf/+inf for one-sided rows.
    """

    H: np.ndarray
    g: np.ndarray
    A: np.ndarray | None = None
    b: np.ndarray | None = None
    C: np.ndarray | None = None
    l: np.ndarray | None = None
    u: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = self.g.shape[0]
        if self.H.shape != (n, n):
            raise ConfigError(f"H must have shape ({n}, {n}), got {self.H.shape}")
        if self.A is None:
            self.A, self.b = np.zeros((0, n)), np.zeros(0)
        if self.C is None:
            self.C, self.l, self.u = np.zeros((0, n)), np.zeros(0), np.zeros(0)
        if self.A.shape[1] != n or self.b is None or self.b.shape != (self.A.shape[0],):
            raise ConfigError(f"A must be (n_eq, {n}) with b (n_eq,), got {self.A.shape} and "
                              f"{None if self.b is None else self.b.shape}")
        n_in = self.C.shape[0]
        if self.C.shape[1] != n or self.l is None or self.u is None or self.l.shape != (n_in,) \
                or self.u.shape != (n_in,):
            raise ConfigError(f"C must be (n_in, {n}) with l, u (n_in,), got {self.C.shape}")

    @classmethod
    def unchecked(cls, H, g, A, b, C, l, u) -> QpProblem:
        """Build without the shape checks (for a caller that preallocates valid arrays)."""
        p = cls.__new__(cls)
        p.H, p.g, p.A, p.b, p.C, p.l, p.u = H, g, A, b, C, l, u
        return p

    @property
    def A_eq(self) -> np.ndarray:
        return self.A

    @property
    def b_eq(self) -> np.ndarray:
        return self.b

    @property
    def n(self) -> int:
        return self.g.shape[0]

    @property
    def n_eq(self) -> int:
        return self.A.shape[0]

    @property
    def n_in(self) -> int:
        return self.C.shape[0]

    def objective(self, x: np.ndarray) -> float:
        return float(0.5 * x @ self.H @ x + self.g @ x)

    def residuals(self, x: np.ndarray) -> tuple[float, float]:
        """(equality residual, inequality violation), both ∞-norms, at x."""
        eq = float(np.max(np.abs(self.A @ x - self.b), initial=0.0))
        Cx = self.C @ x
        viol = np.maximum(self.l - Cx, Cx - self.u)
        return eq, float(np.max(viol, initial=0.0))


class EqualityElimination:
    """The null-space form of an equality-constrained QP, by variable reduction.

    {x : A x = b} = {x₀ + Z z}: the basic variables x_B (one per equality row) are solved
    for from the others, x_B = B⁻¹(b − N x_N), so Z = [−B⁻¹N; I] in the order (x_B, x_N)
    and x₀ = [B⁻¹b; 0] (Nocedal & Wright, Numerical Optimization, section 15.3). The QP
    becomes one over z with inequalities only:

        min ½ zᵀ(ZᵀHZ)z + (Zᵀ(g + H x₀))ᵀz   s.t.  l − C x₀ <= (C Z) z <= u − C x₀

    The basic variables are picked at every update by LU with partial pivoting of Aᵀ
    (LAPACK ``getrf``), so they follow the configuration; Z's identity rows are rewritten
    only when the pick changes. ``update`` returns False when A has (numerically) dependent
    rows (a pivot below ``pivot_tol`` × the largest); the caller then solves with the
    equalities kept.
    """

    def __init__(self, n: int, n_eq: int, *, pivot_tol: float = 1e-10) -> None:
        if not 0 <= n_eq <= n:
            raise ConfigError(f"need 0 <= n_eq <= n, got n_eq = {n_eq}, n = {n}")
        self.n, self.n_eq, self.k = n, n_eq, n - n_eq
        self.pivot_tol = float(pivot_tol)
        self._key: bytes | None = None
        self.Z = np.zeros((n, self.k))
        self.x0 = np.zeros(n)
        self.basic: np.ndarray | None = None
        self.free: np.ndarray | None = None
        self.picks = 0  # how many times the basic variables were (re)picked
        self._A0, self._b0 = np.zeros((0, self.k)), np.zeros(0)  # the reduced QP's (no) equalities
        from scipy.linalg import lapack

        self._getrf, self._trtrs = lapack.dgetrf, lapack.dtrtrs

    def update(self, A: np.ndarray, b: np.ndarray) -> bool:
        """Z and x₀ for this A x = b; False if the rows of A are (numerically) dependent.

        With Aᵀ[perm] = L U (``getrf``: partial pivoting over the variables, so |L| <= 1),
        the basic variables are perm[:n_eq] and, for y = x[perm] = (y₁, y₂),
        A x = b  ⇔  Lᵀ y = U⁻ᵀ b  ⇔  y₁ = L₁⁻ᵀ U⁻ᵀ b − L₁⁻ᵀ L₂ᵀ y₂.
        """
        ne, n = self.n_eq, self.n
        if ne == 0:
            if self.basic is None:
                self.basic, self.free = np.zeros(0, int), np.arange(n)
                self.Z[:] = np.eye(n)
            return True
        lu, piv, info = self._getrf(A.T)
        if info != 0:
            return False
        d = np.abs(lu.diagonal())
        if not d.min() > self.pivot_tol * d.max():  # also catches NaN
            return False
        key = piv.tobytes()
        if key != self._key:  # other basic variables than last step: new identity rows
            perm = np.arange(n)
            for i, p in enumerate(piv):  # getrf's row interchanges, in order
                perm[i], perm[p] = perm[p], perm[i]
            self.basic, self.free = perm[:ne].copy(), perm[ne:].copy()
            self.Z.fill(0.0)
            self.Z[self.free, np.arange(self.k)] = 1.0
            self.x0.fill(0.0)
            self._key = key
            self.picks += 1
        L1 = np.asfortranarray(lu[:ne])
        trtrs = self._trtrs
        W = trtrs(L1, lu[ne:].T, lower=1, trans=1, unitdiag=1)[0]  # L₁⁻ᵀ L₂ᵀ
        c = trtrs(L1, b, lower=0, trans=1)[0]  # U⁻ᵀ b
        y1 = trtrs(L1, c, lower=1, trans=1, unitdiag=1)[0]
        np.negative(W, out=W)
        self.Z[self.basic] = W
        self.x0[self.basic] = y1
        return True

    def reduce(self, p: QpProblem) -> QpProblem:
        """The inequality-only QP over z (call :meth:`update` with p.A, p.b first)."""
        Z, x0 = self.Z, self.x0
        HZ = p.H @ Z
        Hz = Z.T @ HZ
        gz = (p.g + p.H @ x0) @ Z
        Cx = p.C @ x0
        return QpProblem.unchecked(Hz, gz, self._A0, self._b0, p.C @ Z, p.l - Cx, p.u - Cx)

    def expand(self, z: np.ndarray) -> np.ndarray:
        """x = x₀ + Z z."""
        x = self.Z @ z
        x += self.x0
        return x


@dataclass
class Solution:
    """A back-end's answer. ``x`` is None unless ``found``; ``solve_time`` in seconds
    (the back-end's own call, conversions included); ``iterations`` -1 when the back-end
    does not report them; ``z`` the inequality multipliers (> 0: upper bound active,
    < 0: lower bound active) when available."""

    found: bool
    x: np.ndarray | None
    status: str
    iterations: int = -1
    solve_time: float = 0.0
    solver: str = ""
    z: np.ndarray | None = None
    extras: dict = field(default_factory=dict)


def _settings(settings: str | dict | None) -> dict:
    if settings is None:
        settings = "default"
    if isinstance(settings, str):
        if settings not in SETTINGS:
            raise UnknownNameError("settings group", settings, SETTINGS)
        return dict(SETTINGS[settings])
    if isinstance(settings, dict):
        base = dict(SETTINGS[settings.get("group", "default")]) if "group" in settings else dict(SETTINGS["default"])
        unknown = set(settings) - set(base) - {"group"}
        if unknown:
            raise ConfigError(f"unknown tolerance settings {sorted(unknown)}; valid: {sorted(base)}")
        base.update({k: v for k, v in settings.items() if k != "group"})
        return base
    raise ConfigError(f"settings must be a group name ({', '.join(SETTINGS)}) or a dict, got {settings!r}")


# ---------------------------------------------------------------------- proxsuite
class ProxsuiteSolver:
    """Native dense ProxQP, one object per problem size, warm-started and reused.

    Args:
        settings: a :data:`SETTINGS` group name or a dict of its keys.
        options: raw proxsuite settings (attribute names of ``proxqp.Settings``).
        warm_start: start each solve from the previous result of the same size.
        update_preconditioner: recompute the Ruiz equilibration at every update (False:
            keep the one computed at the object's first solve; the problems of one
            contact set differ little from step to step).
        backend: dense back-end ``"automatic"``, ``"primal_dual_ldlt"``, ``"primal_ldlt"``.
        precondition: compute proxsuite's Ruiz equilibration at a new object's first solve
            (and apply it at every update). Off, each update skips that scaling: measured 30 %
            faster on the QP controller's problems at the same accuracy.
    """

    name = "proxsuite"

    def __init__(self, settings: str | dict | None = "default", *, options: dict | None = None,
                 warm_start: bool = True, update_preconditioner: bool = False,
                 backend: str = "automatic", cache_size: int = 8, precondition: bool = True) -> None:
        from proxsuite import proxqp

        self._proxqp = proxqp
        self.settings = _settings(settings)
        self.options = dict(options or {})
        self.warm_start = bool(warm_start)
        self.update_preconditioner = bool(update_preconditioner) and bool(precondition)
        self.precondition = bool(precondition)
        backends = {
            "automatic": proxqp.dense.DenseBackend.Automatic,
            "primal_dual_ldlt": proxqp.dense.DenseBackend.PrimalDualLDLT,
            "primal_ldlt": proxqp.dense.DenseBackend.PrimalLDLT,
        }
        if backend not in backends:
            raise UnknownNameError("proxsuite dense backend", backend, backends)
        self._backend = backends[backend]
        self.cache_size = int(cache_size)
        self._qps: dict[tuple[int, int, int], object] = {}
        self._cold: set[tuple[int, int, int]] = set()
        #: objects created so far (a test and the benchmark read it)
        self.created = 0
        self._status = {
            proxqp.QPSolverOutput.PROXQP_SOLVED: "solved",
            proxqp.QPSolverOutput.PROXQP_MAX_ITER_REACHED: "max_iter",
            proxqp.QPSolverOutput.PROXQP_PRIMAL_INFEASIBLE: "infeasible",
            proxqp.QPSolverOutput.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "infeasible",
            proxqp.QPSolverOutput.PROXQP_DUAL_INFEASIBLE: "failed",
            proxqp.QPSolverOutput.PROXQP_NOT_RUN: "failed",
        }

    def _new(self, key: tuple[int, int, int]):
        proxqp = self._proxqp
        n, n_eq, n_in = key
        qp = proxqp.dense.QP(n, n_eq, n_in, False, proxqp.dense.HessianType.Dense, self._backend)
        s = qp.settings
        s.eps_abs = float(self.settings["eps_abs"])
        s.eps_rel = float(self.settings["eps_rel"])
        s.max_iter = int(self.settings["max_iter"])
        s.verbose = False
        s.compute_timings = False
        for k, v in self.options.items():
            if not hasattr(s, k):
                raise ConfigError(f"proxsuite has no setting {k!r}")
            setattr(s, k, v)
        if len(self._qps) >= self.cache_size:
            self._qps.pop(next(iter(self._qps)))
        self.created += 1
        return qp

    def reset(self) -> None:
        """Forget every solver object (the next solve of each size starts cold)."""
        self._qps.clear()
        self._cold.clear()

    def solve(self, p: QpProblem, x0: np.ndarray | None = None) -> Solution:
        proxqp = self._proxqp
        key = (p.n, p.n_eq, p.n_in)
        t0 = time.perf_counter()
        try:
            qp = self._qps.get(key)
            C, l, u = p.C, p.l, p.u
            if qp is None:
                qp = self._new(key)
                qp.settings.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                qp.init(p.H, p.g, p.A, p.b, C, l, u, self.precondition)
                self._qps[key] = qp
                qp.solve()
            else:
                warm = self.warm_start and key not in self._cold
                qp.settings.initial_guess = (
                    proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                    if warm
                    else proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
                )
                qp.update(p.H, p.g, p.A, p.b, C, l, u, self.update_preconditioner)
                qp.solve()
            res = qp.results
            status = self._status.get(res.info.status, "failed")
            x = res.x
            if status == "solved" and not np.all(np.isfinite(x)):
                status = "failed"
        except Exception as exc:  # a back-end error is data too
            self._qps.pop(key, None)
            return Solution(False, None, "failed", -1, time.perf_counter() - t0, self.name, extras={"error": repr(exc)})
        dt = time.perf_counter() - t0
        found = status == "solved"
        if found:
            self._cold.discard(key)
        else:
            self._cold.add(key)  # a failed result is no start for the next step
        return Solution(found, x.copy() if found else None, status, int(res.info.iter), dt, self.name,
                        z=res.z.copy() if found else None)


# ---------------------------------------------------------------------- daqp
class DaqpSolver:
    """Native DAQP (a dual active-set method, exact up to rounding), warm-started: each
    solve starts from the active set of the previous solve of the same size.

    One call of ``daqp.solve`` per problem, with per-size buffers for the stacked rows and
    the previous active set (passed as DAQP's ``sense`` flags: active at the upper or the
    lower bound). Measured on the QP controller's problems, this one-shot call takes 50 µs
    where ``daqp.Model.update`` + ``solve`` on the same problem take 70 µs. Equalities
    become rows of sense 5; infinite bounds become ±1e30. H must be positive definite (the
    QP controller's is).
    """

    name = "daqp-native"
    _BIG = 1e30
    _STATUS = {1: "solved", 2: "solved", -1: "infeasible", -4: "max_iter"}
    _ACTIVE_UPPER, _ACTIVE_LOWER, _EQUALITY = 1, 3, 5

    def __init__(self, settings: str | dict | None = "default", *, options: dict | None = None,
                 warm_start: bool = True, cache_size: int = 8) -> None:
        import daqp

        self._solve = daqp.solve
        self.settings = _settings(settings)
        self.options = _daqp_options(self.settings)
        self.options.update(options or {})
        self.warm_start = bool(warm_start)
        self.cache_size = int(cache_size)
        self._entries: dict[tuple[int, int, int], list] = {}
        self.created = 0

    def reset(self) -> None:
        self._entries.clear()

    def solve(self, p: QpProblem, x0: np.ndarray | None = None) -> Solution:
        key = (p.n, p.n_eq, p.n_in)
        t0 = time.perf_counter()
        ne, m = p.n_eq, p.n_eq + p.n_in
        try:
            entry = self._entries.get(key)
            if entry is None:
                sense = np.zeros(m, dtype=c_int)
                sense[:ne] = self._EQUALITY
                entry = [np.empty((m, p.n)), np.empty(m), np.empty(m), sense]
                if len(self._entries) >= self.cache_size:
                    self._entries.pop(next(iter(self._entries)))
                self._entries[key] = entry
                self.created += 1
            M, bu, bl, sense = entry
            if ne:
                M[:ne] = p.A
                M[ne:] = p.C
                bu[:ne] = p.b
                bl[:ne] = p.b
                A_rows = M
            else:
                A_rows = p.C  # no stacking to do
            np.minimum(p.u, self._BIG, out=bu[ne:])
            np.maximum(p.l, -self._BIG, out=bl[ne:])
            x, _, flag, info = self._solve(p.H, p.g, A_rows, bu, bl, sense, **self.options)
        except Exception as exc:
            self._entries.pop(key, None)
            return Solution(False, None, "failed", -1, time.perf_counter() - t0, self.name, extras={"error": repr(exc)})
        status = self._STATUS.get(flag, "failed")
        x = np.asarray(x, float)
        if status == "solved" and not math.isfinite(x.sum()):
            status = "failed"
        if status != "solved":
            self._entries.pop(key, None)  # restart from scratch: no stale active set
            return Solution(False, None, status, int(info.get("iterations", -1)), time.perf_counter() - t0, self.name)
        z = np.asarray(info["lam"], float)[ne:]
        if self.warm_start:  # the next solve of this size starts from this active set
            s_in = sense[ne:]
            if z.any():
                s_in.fill(0)
                s_in[z > 0] = self._ACTIVE_UPPER
                s_in[z < 0] = self._ACTIVE_LOWER
            elif s_in.any():
                s_in.fill(0)
        return Solution(True, x, "solved", info["iterations"], time.perf_counter() - t0, self.name, z=z)


# ---------------------------------------------------------------------- qpsolvers
class QpsolversSolver:
    """Any solver of qpsolvers, by name, warm-started with the previous x where supported.

    ``l <= C x <= u`` becomes the one-sided ``G x <= h`` of qpsolvers (finite rows only).
    """

    def __init__(self, name: str, settings: str | dict | None = "default", *, options: dict | None = None,
                 warm_start: bool = True) -> None:
        import qpsolvers

        self._qpsolvers = qpsolvers
        self.solver = name
        self.name = name if name in QPSOLVERS_NAMES else f"qpsolvers:{name}"
        self.settings = _settings(settings)
        conv = OPTION_NAMES.get(name)
        self.options = conv(self.settings) if conv else {}
        self.options.update(options or {})
        self.warm_start = bool(warm_start)
        self._x: dict[int, np.ndarray] = {}
        self.created = 1

    def reset(self) -> None:
        self._x.clear()

    def solve(self, p: QpProblem, x0: np.ndarray | None = None) -> Solution:
        qs = self._qpsolvers
        t0 = time.perf_counter()
        up = np.isfinite(p.u)
        lo = np.isfinite(p.l)
        G = np.vstack([p.C[up], -p.C[lo]])
        h = np.concatenate([p.u[up], -p.l[lo]])
        prob = qs.Problem(p.H, p.g, G if G.shape[0] else None, h if G.shape[0] else None,
                          p.A if p.n_eq else None, p.b if p.n_eq else None)
        init = x0 if x0 is not None else (self._x.get(p.n) if self.warm_start else None)
        status = "failed"
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                sol = qs.solve_problem(prob, solver=self.solver, initvals=init, **self.options)
            found = bool(sol.found) and sol.x is not None and bool(np.all(np.isfinite(sol.x)))
            status = "solved" if found else self._why(sol)
        except Exception as exc:  # qpsolvers and the back-ends raise several types
            msg = str(exc).lower()
            status = "infeasible" if ("inconsistent" in msg or "infeasible" in msg) else "failed"
            return Solution(False, None, status, -1, time.perf_counter() - t0, self.name, extras={"error": repr(exc)})
        dt = time.perf_counter() - t0
        it = self._iterations(sol)
        if not found:
            self._x.pop(p.n, None)
            return Solution(False, None, status, it, dt, self.name)
        x = np.asarray(sol.x, float)
        self._x[p.n] = x
        z = None
        if sol.z is not None and len(sol.z) == G.shape[0]:
            z = np.zeros(p.n_in)
            nu = int(up.sum())
            z[up] += sol.z[:nu]
            z[lo] -= sol.z[nu:]
        return Solution(True, x, "solved", it, dt, self.name, z=z)

    @staticmethod
    def _iterations(sol) -> int:
        info = sol.extras.get("info") if sol.extras else None
        for attr in ("iter", "iterations"):
            if info is not None and hasattr(info, attr):
                return int(getattr(info, attr))
        return -1

    @staticmethod
    def _why(sol) -> str:
        text = " ".join(str(v) for v in (sol.extras or {}).values()).lower()
        info = (sol.extras or {}).get("info")
        if info is not None:
            text += " " + str(getattr(info, "status", "")).lower()
        if "infeasible" in text and "dual" not in text:
            return "infeasible"
        if "max" in text and "iter" in text:
            return "max_iter"
        return "failed"


# ---------------------------------------------------------------------- registry
def _qpsolvers_installed() -> list[str]:
    try:
        import qpsolvers
    except ImportError:
        return []
    return list(qpsolvers.available_solvers)


def available_solvers() -> list[str]:
    """Back-end names that work here: ``proxsuite`` (if installed) and every installed
    qpsolvers solver (the five wbc names plainly, any other as ``qpsolvers:<name>``)."""
    out = []
    try:
        import proxsuite  # noqa: F401

        out.append("proxsuite")
    except ImportError:
        pass
    try:
        import daqp

        if hasattr(daqp, "Model"):
            out.append("daqp-native")
    except ImportError:
        pass
    for s in _qpsolvers_installed():
        out.append(s if s in QPSOLVERS_NAMES else f"qpsolvers:{s}")
    return out


def make_solver(name: str = "proxsuite", settings: str | dict | None = "default", *,
                options: dict | None = None, **kw):
    """The back-end object ``name`` (see the module docstring); raises SolverNotFound."""
    if not isinstance(name, str):
        raise ConfigError(f"solver must be a name, got {name!r}")
    available = available_solvers()
    if name == "proxsuite":
        if "proxsuite" not in available:
            raise SolverNotFound("QP solver", name, available, hint="Install it with: pip install proxsuite")
        return ProxsuiteSolver(settings, options=options, **kw)
    if name == "daqp-native":
        if "daqp-native" not in available:
            raise SolverNotFound("QP solver", name, available, hint="Install it with: pip install daqp")
        return DaqpSolver(settings, options=options, **kw)
    sub = name.split(":", 1)[1] if name.startswith("qpsolvers:") else name
    if sub in _qpsolvers_installed():
        return QpsolversSolver(sub, settings, options=options, **kw)
    if sub in QPSOLVERS_KNOWN:
        hint = f"{sub!r} is not installed; install it with: pip install qpsolvers[{sub}]"
    else:
        hint = ("Solvers qpsolvers can drive: " + ", ".join(QPSOLVERS_KNOWN)
                + "; install one with: pip install qpsolvers[NAME]")
    raise SolverNotFound("QP solver", name, available, hint=hint)


def solve_qp(problem: QpProblem, solver: str = "proxsuite", settings: str | dict | None = "default",
             *, options: dict | None = None) -> Solution:
    """Solve ``problem`` once with back-end ``solver`` (a fresh, cold solver object)."""
    return make_solver(solver, settings, options=options).solve(problem)


__all__ = [
    "OPTION_NAMES", "SETTINGS", "DaqpSolver", "ProxsuiteSolver", "QpProblem", "QpsolversSolver", "Solution",
    "available_solvers", "make_solver", "solve_qp",
]
